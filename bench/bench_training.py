"""Frames per second of the training loop (`training.protocol.train`) at the paper's sizes: float32 against bfloat16.

Both loops are `train()` itself, one epoch each, on the same real training windows of the corpus (the paper's
window n = 129, span k = 9, and a 2-layer BLSTM of 128 units per direction by default). "float32" is float32
with batch 32, the notebooks' setting; "fast" is bfloat16 autocast on the CPU's matrix units with a larger
batch (it needs a CPU with AMX or AVX512-BF16; `make paper` trains in float32 at the larger batch). The loops alternate (float32, fast, float32, ...) so a
busy machine slows them alike, and the median of the repeats is reported, with the ratio of the medians.
A frame is one time step of one training window; the epoch time includes the validation pass and the
checkpoint, as in a real run.

    .venv/bin/python bench/bench_training.py                     # paper sizes on the quick corpus
    .venv/bin/python bench/bench_training.py --hidden 32 --n-steps 64 --fast-batch 32   # CI sizes (core/sizes.py)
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
from headpose_lib.features.store import ensure_features
from headpose_lib.models.blstm import BLSTM, BLSTMConfig
from headpose_lib.models.registry import SETUPS, setup_utterances
from headpose_lib.models.windows import (
    WindowConfig,
    WindowSet,
    load_sequences,
    span_loss,
)
from headpose_lib.synthetic.generator import ensure_corpus
from headpose_lib.training.protocol import TrainConfig, train


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; the defaults are the paper's window and our paper-scale model."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--corpus", default=None, help="corpus folder (default: $HEADPOSE_CORPUS or data/synthetic)")
    p.add_argument("--n-steps", type=int, default=129, help="window length n")
    p.add_argument("--span-k", type=int, default=9, help="frames predicted per step k")
    p.add_argument("--hidden", type=int, default=128, help="LSTM units per direction and layer")
    p.add_argument("--windows", type=int, default=4096, help="training windows per epoch")
    p.add_argument("--float32-batch", type=int, default=CI.batch_size, help="batch of the float32 loop")
    p.add_argument("--fast-batch", type=int, default=128, help="batch of the fast loop (bfloat16 autocast)")
    p.add_argument("--repeats", type=int, default=3, help="epochs of each loop; the median is reported")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    return p.parse_args(argv)


def windows(corpus, cfg: WindowConfig, n: int, setup: str = "speaker_AB") -> tuple[WindowSet, WindowSet]:
    """The first n training windows and 256 validation windows of a setup (the role's kept tracks)."""
    ensure_corpus(corpus)
    prepared, store, split = ensure_prepared(corpus), ensure_features(corpus), ensure_splits(corpus)
    role = SETUPS[setup][0]
    sets = []
    for name, count in (("train", n), ("val", 256)):
        ws = WindowSet.build(load_sequences(store, prepared, setup_utterances(split.of(name, role), setup), role), cfg)
        sets.append(WindowSet(ws.x[:count], ws.y[:count], ws.mask[:count], ws.utt_index[:count],
                              ws.starts[:count], cfg))
    return sets[0], sets[1]


def epoch_seconds(tr: WindowSet, va: WindowSet, make_model, loss_fn, batch: int, autocast: str | None) -> float:
    """Seconds of one epoch of train() (training, validation and checkpoint) of make_model()'s fresh weights."""
    cfg = TrainConfig(max_epochs=1, seed=0, autocast=autocast)
    torch.manual_seed(0)
    model = make_model()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train(model, loss_fn, lambda e: tr.batches(batch, True, torch.Generator().manual_seed(e)),
              lambda: va.batches(256, False), Path(tmp), cfg, model.model_config(), progress=False)
        return time.perf_counter() - t0


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    wcfg = WindowConfig(n_steps=args.n_steps, span_k=args.span_k, hop=CI.train_hop)
    mcfg = BLSTMConfig(n_hidden=args.hidden, n_layers=2, span_k=args.span_k)
    tr, va = windows(args.corpus, wcfg, args.windows)
    frames = len(tr) * args.n_steps
    loops = {"float32": (args.float32_batch, None), "fast": (args.fast_batch, "bf16")}
    print(f"training windows {len(tr)} x n {args.n_steps} = {frames} frames per epoch; hidden {args.hidden}, "
          f"k {args.span_k}, {args.threads} threads", flush=True)
    epoch_seconds(tr, va, lambda: BLSTM(mcfg), span_loss, args.fast_batch, "bf16")  # warm up both kernels once, untimed
    times = {k: [] for k in loops}
    for _ in range(args.repeats):
        for name, (batch, ac) in loops.items():
            times[name].append(epoch_seconds(tr, va, lambda: BLSTM(mcfg), span_loss, batch, ac))
    med = {k: statistics.median(v) for k, v in times.items()}
    for name, (batch, ac) in loops.items():
        print(f"{name:<7} batch {batch:>4} {ac or 'float32':<8} epoch median {med[name]:7.2f} s "
              f"(runs {', '.join(f'{t:.2f}' for t in times[name])})  {frames / med[name]:9.0f} frames/s")
    print(f"fast / float32: {med['float32'] / med['fast']:.2f}x frames per second")


if __name__ == "__main__":
    main()
