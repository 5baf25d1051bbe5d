"""Does bfloat16 autocast with a larger batch keep the result? Full CI-size training runs, float32 against bf16.

Notebook 05's speaker_A BLSTM (n = 64, k = 9, 32 units, hop 8, patience 2, 8 epochs) is trained from
scratch with several seeds in each setting: today's float32 with batch 32, bf16 autocast with the same batch, and
bf16 with a larger batch (the same windows per epoch, fewer updates). It prints each run's best validation loss and wall time, the mean and
spread over seeds of each setting, and whether each mean differs from float32's by less than the spread of the seeds.
bf16 at batch 32 isolates the precision; bf16 at the larger batch is what `make paper` uses.

    .venv/bin/python bench/bench_autocast.py                     # 3 seeds, bf16 batch 128
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.features.store import ensure_features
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
    p.add_argument("--hidden", type=int, default=32, help="LSTM units per direction and layer")
    p.add_argument("--epochs", type=int, default=8, help="epoch cap, as notebook 05")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    return p.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    ensure_corpus(args.corpus)
    prepared, store, split = ensure_prepared(args.corpus), ensure_features(args.corpus), ensure_splits(args.corpus)
    wcfg = WindowConfig(n_steps=64, span_k=9, hop=8)
    sets = {name: WindowSet.build(load_sequences(store, prepared, setup_utterances(split.of(name), "speaker_A"),
                                                 "speaker"), wcfg) for name in ("train", "val")}

    settings = {"float32, batch 32": (32, None), "bf16, batch 32": (32, "bf16"),
                f"bf16, batch {args.fast_batch}": (args.fast_batch, "bf16")}
    best = {k: [] for k in settings}
    for seed in range(args.seeds):
        for name, (batch, ac) in settings.items():
            torch.manual_seed(seed)
            model = BLSTM(BLSTMConfig(n_hidden=args.hidden, n_layers=2, span_k=9))
            cfg = TrainConfig(patience=2, max_epochs=args.epochs, seed=seed, autocast=ac)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                r = train(model, span_loss, lambda e, b=batch, s=seed: sets["train"].batches(
                          b, True, torch.Generator().manual_seed(s * 100003 + e)),
                          lambda: sets["val"].batches(256, False), Path(tmp), cfg, model.model_config(), progress=False)
                wall = time.perf_counter() - t0
            best[name].append(r.best_val_loss)
            print(f"seed {seed}  {name:<18} best validation loss {r.best_val_loss:.4f} (epoch {r.best_epoch}) "
                  f"in {wall:.0f} s", flush=True)
    stat = {k: (statistics.mean(v), statistics.stdev(v) if len(v) > 1 else 0.0) for k, v in best.items()}
    for k, (m, s) in stat.items():
        print(f"{k:<18} mean {m:.4f}  sd over seeds {s:.4f}")
    (m0, s0), *others = stat.values()
    for name, (m1, s1) in zip(list(stat)[1:], others):
        print(f"{name} - float32: difference of the means {m1 - m0:+.4f}; largest seed sd {max(s0, s1):.4f}: "
              f"{'within' if abs(m1 - m0) <= max(s0, s1) else 'outside'} the run-to-run spread")


if __name__ == "__main__":
    main()
