"""Does bfloat16 autocast with a larger batch keep the result? Full CI-size training runs, float32 against bf16.

Notebook 05's speaker_A BLSTM at the CI sizes (`core.sizes.CI`: its window, units, stride, patience and epoch cap)
is trained from scratch with several seeds in each setting: float32 with batch 32, bf16 autocast with the same batch, and
bf16 with a larger batch (the same windows per epoch, fewer updates). It prints each run's best validation loss and wall time, the mean and
spread over seeds of each setting, and whether each mean differs from float32's by less than the spread of the seeds.
bf16 at batch 32 isolates the precision; bf16 at the larger batch is what `results/paper/` was trained with (a CPU with AMX
or AVX512-BF16 runs it; `make paper` trains in float32 at the larger batch). Each run's best
weights are scored again in float32 as well, so that every setting is judged by the same arithmetic.

`--model speech_prior` does the same for our CVAE's speech prior (notebook 09): fitted, with notebook 09's
protocol, to the codes of notebook 09's speaker_AB sequence CVAE (from its checkpoint cache, trained first if
need be), which stays frozen. Its loss is -log P(codes | speech), so lower is better and it may be negative.

    .venv/bin/python bench/bench_autocast.py                     # 3 seeds, bf16 batch 128
    .venv/bin/python bench/bench_autocast.py --model speech_prior
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from headpose_lib.core.sizes import CI
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.evaluation import scoring
from headpose_lib.features.store import ensure_features
from headpose_lib.models import speech_prior
from headpose_lib.models.blstm import BLSTM, BLSTMConfig
from headpose_lib.models.registry import setup_utterances
from headpose_lib.models.windows import (
    WindowConfig,
    WindowSet,
    load_sequences,
    span_loss,
)
from headpose_lib.synthetic.generator import ensure_corpus
from headpose_lib.training.protocol import TrainConfig, train


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; the defaults are notebook 05's."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--corpus", default=None, help="corpus folder (default: $HEADPOSE_CORPUS or data/synthetic)")
    p.add_argument("--seeds", type=int, default=3, help="training seeds per setting")
    p.add_argument("--fast-batch", type=int, default=128, help="batch of the bf16 runs")
    p.add_argument("--hidden", type=int, default=CI.n_hidden, help="LSTM units per direction and layer")
    p.add_argument("--epochs", type=int, default=CI.max_epochs, help="epoch cap, as notebook 05")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    p.add_argument("--model", choices=("blstm", "speech_prior"), default="blstm", help="what is trained")
    return p.parse_args(argv)


def blstm_run(store, prepared, split, hidden: int):
    """Notebook 05's speaker_A BLSTM: make_model, its loss and its train and validation windows."""
    wcfg = WindowConfig(n_steps=CI.n_steps, span_k=CI.span_k, hop=CI.train_hop)
    sets = {name: WindowSet.build(load_sequences(store, prepared, setup_utterances(split.of(name), "speaker_A"),
                                                 "speaker"), wcfg) for name in ("train", "val")}
    return lambda: BLSTM(BLSTMConfig(n_hidden=hidden, n_layers=CI.n_layers, span_k=CI.span_k)), span_loss, sets


def prior_run(corpus, store, prepared, split):
    """Notebook 09's speaker_AB speech prior on its frozen sequence CVAE: make_model, its loss and its windows."""
    sz = scoring.Sizes()
    cvae, ckpt = scoring.ensure_sequence_cvae(corpus, "speaker_AB", sz, False)
    wcfg = WindowConfig(**ckpt["extra"]["window"])
    sets = {name: WindowSet.build(load_sequences(store, prepared, setup_utterances(split.of(name, "speaker"), "speaker_AB"),
                                                 "speaker"), wcfg) for name in ("train", "val")}

    def make_model():
        prior = speech_prior.SpeechPriorCVAE(speech_prior.SpeechPriorConfig(cvae=cvae.model_config(), n_hidden=sz.n_hidden))
        prior.cvae.load_state_dict(cvae.state_dict())
        return prior
    return make_model, speech_prior.loss, sets


@torch.no_grad()
def float32_loss(model, loss_fn, batches) -> float:
    """The mean validation loss of a model's weights in float32, weighted by the batches' sizes."""
    model.eval()
    total = n = 0
    for batch in batches:
        out = loss_fn(model, batch)  # a tensor, or a dict with the loss under "loss"
        total, n = total + float(out["loss"] if isinstance(out, dict) else out) * len(batch[0]), n + len(batch[0])
    return total / n


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    corpus = ensure_corpus(args.corpus)
    prepared, store, split = ensure_prepared(corpus), ensure_features(corpus), ensure_splits(corpus)
    make_model, loss_fn, sets = (blstm_run(store, prepared, split, args.hidden) if args.model == "blstm"
                                 else prior_run(corpus, store, prepared, split))

    b = CI.batch_size
    settings = {f"float32, batch {b}": (b, None), f"bf16, batch {b}": (b, "bf16"),
                f"bf16, batch {args.fast_batch}": (args.fast_batch, "bf16")}
    best = {k: [] for k in settings}
    best32 = {k: [] for k in settings}  # the best weights scored in float32
    for seed in range(args.seeds):
        for name, (batch, ac) in settings.items():
            torch.manual_seed(seed)
            model = make_model()
            cfg = TrainConfig(patience=CI.patience, max_epochs=args.epochs, seed=seed, autocast=ac)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                r = train(model, loss_fn, lambda e, b=batch, s=seed: sets["train"].batches(
                          b, True, torch.Generator().manual_seed(s * 100003 + e)),
                          lambda: sets["val"].batches(256, False), Path(tmp), cfg, model.model_config(), progress=False)
                wall = time.perf_counter() - t0
            best[name].append(r.best_val_loss)
            best32[name].append(float32_loss(model, loss_fn, sets["val"].batches(256, False)))  # it holds the best weights
            print(f"seed {seed}  {name:<18} best validation loss {r.best_val_loss:.4f} (epoch {r.best_epoch}; in float32 "
                  f"{best32[name][-1]:.4f}) in {wall:.0f} s", flush=True)
    for label, runs in (("as trained", best), ("in float32", best32)):
        stat = {k: (statistics.mean(v), statistics.stdev(v) if len(v) > 1 else 0.0) for k, v in runs.items()}
        for k, (m, s) in stat.items():
            print(f"{label}: {k:<18} mean {m:.4f}  sd over seeds {s:.4f}")
        (m0, s0), *others = stat.values()
        for name, (m1, s1) in zip(list(stat)[1:], others):
            print(f"{label}: {name} - float32: difference of the means {m1 - m0:+.4f}; largest seed sd {max(s0, s1):.4f}: "
                  f"{'within' if abs(m1 - m0) <= max(s0, s1) else 'outside'} the run-to-run spread")


if __name__ == "__main__":
    main()
