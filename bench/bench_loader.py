"""Frames per second of the real training loop (WindowSet batches, masked MSE, RMSprop) against a bare loop.

The requirement: the training loop runs at 80% or more of the frames per second of a bare nn.LSTM forward
and backward loop over the same model and batch size on tensors already in memory. The loops run side by
side, interleaved batch by batch so a busy machine slows them alike; an epoch is the training set's number
of full batches, and the median epoch of each loop is reported (with the median single step beside it,
which shrugs off bursts of load from other processes). The bare loop is timed with and without the
optimizer step; the real loop's time includes fetching each batch and reshuffling at every epoch.
A frame is one time step of one window (batch * n_steps per batch), counted the same way in every loop.

    .venv/bin/python bench/bench_loader.py                 # quick corpus, batch 32, n 64, k 9
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch import nn

from headpose_lib.corpus.prepare import ensure_prepared
from headpose_lib.corpus.splits import ensure_splits
from headpose_lib.features.store import ensure_features
from headpose_lib.models.windows import WindowConfig, WindowSet, load_sequences, masked_mse
from headpose_lib.synthetic.generator import ensure_corpus


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; the defaults are the quick corpus's speaker training set."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--corpus", default=None, help="corpus folder (default: $HEADPOSE_CORPUS or data/synthetic)")
    p.add_argument("--role", default="speaker", choices=("speaker", "listener"), help="whose head track")
    p.add_argument("--batch", type=int, default=32, help="windows per batch")
    p.add_argument("--n-steps", type=int, default=64, help="time steps per window, 29..129")
    p.add_argument("--span-k", type=int, default=9, help="frames predicted per step, 1..29")
    p.add_argument("--n-hidden", type=int, default=64, help="hidden units per direction")
    p.add_argument("--n-layers", type=int, default=2, help="stacked bidirectional layers")
    p.add_argument("--repeats", type=int, default=5, help="timed epochs of each loop; the median is reported")
    p.add_argument("--warmup", type=int, default=1, help="untimed epochs of each loop first")
    p.add_argument("--max-batches", type=int, default=0, help="batches per epoch (0: the whole training set)")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    p.add_argument("--seed", type=int, default=0, help="seed for weights, data and shuffling")
    return p.parse_args(argv)


class SpanBLSTM(nn.Module):
    """A representative deep BLSTM: nn.LSTM then a linear read-out of k frames of rotation per step."""

    def __init__(self, n_hidden: int, n_layers: int, span_k: int):
        super().__init__()
        self.span_k = span_k
        self.lstm = nn.LSTM(40, n_hidden, num_layers=n_layers, bidirectional=True, batch_first=True)
        self.head = nn.Linear(2 * n_hidden, span_k * 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, n, k, 3) from (batch, n, 40)."""
        h, _ = self.lstm(x)  # (batch, n, 2 * n_hidden)
        return self.head(h).view(x.shape[0], x.shape[1], self.span_k, 3)  # (batch, n, k, 3)


def bare_step(model, opt, x, y, step: bool) -> None:
    """Forward and backward (and the optimizer step if asked) on one batch already in memory."""
    opt.zero_grad(set_to_none=True)
    loss = ((model(x) - y) ** 2).mean()  # (batch, n, k, 3) -> scalar
    loss.backward()
    if step:
        opt.step()


def real_step(model, opt, batches) -> None:
    """One step of the training loop: the next WindowSet batch, masked MSE, RMSprop step."""
    x, y, mask = next(batches)  # x (batch, n, 40), y (batch, n, k, 3), mask (batch, n, k)
    opt.zero_grad(set_to_none=True)
    loss = masked_mse(model(x), y, mask)
    loss.backward()
    opt.step()


def epoch(loops: dict, n_batches: int) -> dict[str, list[float]]:
    """Seconds of every step of every loop, the loops interleaved batch by batch so they share the load."""
    times: dict[str, list[float]] = {name: [] for name in loops}
    for _ in range(n_batches):
        for name, run in loops.items():
            start = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - start)
    return times


def main(argv=None) -> None:
    """Load the quick corpus's training windows once, then time the bare and the real loops alternately."""
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    cfg = WindowConfig(n_steps=args.n_steps, span_k=args.span_k)

    t0 = time.perf_counter()
    ensure_corpus(args.corpus)  # the default synthetic corpus is generated if missing
    store, prepared = ensure_features(args.corpus), ensure_prepared(args.corpus)
    train = ensure_splits(args.corpus).of("train")
    t1 = time.perf_counter()
    seqs = load_sequences(store, prepared, train, args.role)
    windows = WindowSet.build(seqs, cfg)
    t2 = time.perf_counter()
    n_batches = windows.n_batches(args.batch, drop_last=True)
    n_batches = min(n_batches, args.max_batches) if args.max_batches > 0 else n_batches

    model = SpanBLSTM(args.n_hidden, args.n_layers, args.span_k)
    opt = torch.optim.RMSprop(model.parameters(), lr=1e-3)
    x = torch.randn(args.batch, args.n_steps, 40)                # (batch, n, 40) already in memory
    y = torch.randn(args.batch, args.n_steps, args.span_k, 3)    # (batch, n, k, 3)
    gen = torch.Generator().manual_seed(args.seed)
    state = {"batches": iter(())}

    def real():
        """A real step, starting a new shuffled epoch of the WindowSet when the last one is used up."""
        try:
            real_step(model, opt, state["batches"])
        except StopIteration:
            state["batches"] = windows.batches(args.batch, shuffle=True, generator=gen, drop_last=True)
            real_step(model, opt, state["batches"])

    loops = {"bare forward+backward": lambda: bare_step(model, opt, x, y, step=False),
             "bare forward+backward+step": lambda: bare_step(model, opt, x, y, step=True),
             "real loop (WindowSet)": real}
    for _ in range(args.warmup):
        epoch(loops, n_batches)
    per_epoch: dict[str, list[float]] = {name: [] for name in loops}  # frames/s of each timed epoch
    per_step: dict[str, list[float]] = {name: [] for name in loops}   # seconds of each timed step
    frames = n_batches * args.batch * args.n_steps
    for _ in range(args.repeats):
        for name, t in epoch(loops, n_batches).items():
            per_epoch[name].append(frames / sum(t))
            per_step[name].extend(t)

    med = {name: statistics.median(r) for name, r in per_epoch.items()}
    step_fps = {name: args.batch * args.n_steps / statistics.median(t) for name, t in per_step.items()}
    print(f"corpus {store.root.parent.parent.name}, role {args.role}: {len(seqs)} training utterances, "
          f"{seqs.n_frames} frames -> {len(windows)} windows (n {args.n_steps}, k {args.span_k}, hop {cfg.train_hop}), "
          f"{windows.nbytes / 2**20:.1f} MiB")
    print(f"load corpus {t1 - t0:.1f} s, cut windows once {t2 - t1:.1f} s")
    print(f"model: nn.LSTM(40, {args.n_hidden}, {args.n_layers} layers, bidirectional) + Linear to {3 * args.span_k}, "
          f"RMSprop; batch {args.batch}, {n_batches} batches per epoch, {args.threads} threads, "
          f"{args.repeats} epochs each (median)")
    print(f"{'':28s} {'epoch median':>14s} {'(min .. max)':>22s} {'step median':>14s}")
    for name, r in per_epoch.items():
        print(f"{name:28s} {med[name]:9.0f} fr/s  ({min(r):8.0f} .. {max(r):8.0f})  {step_fps[name]:9.0f} fr/s")
    noisy = any(max(r) > 1.5 * min(r) for r in per_epoch.values())
    if noisy:
        print("epochs vary by more than 1.5x: the cores are shared with other work, so the verdict uses the step "
              "medians" + (" (or rerun with --threads 1)" if args.threads > 1 else ""))
    real_fps, real_step_fps = med["real loop (WindowSet)"], step_fps["real loop (WindowSet)"]
    for name in ("bare forward+backward", "bare forward+backward+step"):
        by_epoch, by_step = real_fps / med[name], real_step_fps / step_fps[name]
        verdict = by_step if noisy else by_epoch
        print(f"ratio real / {name:28s} epochs {by_epoch:.2f}, steps {by_step:.2f}  "
              f"({'meets' if verdict >= 0.8 else 'MISSES'} the 0.80 requirement)")

if __name__ == "__main__":
    main()
