"""Forward+backward time of ScratchLSTM vs torch.nn.LSTM on one training-size batch, measured side by side."""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

from headpose_lib.models.lstm import ScratchLSTM, copy_from_torch


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; the defaults are one training batch of the deep BLSTM."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--batch", type=int, default=32, help="sequences per batch")
    p.add_argument("--time", type=int, default=129, help="frames per sequence")
    p.add_argument("--n-input", type=int, default=40, help="features per frame (40 audio features)")
    p.add_argument("--n-hidden", type=int, default=128, help="hidden units per direction")
    p.add_argument("--n-layers", type=int, default=2, help="stacked layers")
    p.add_argument("--bidirectional", action=argparse.BooleanOptionalAction, default=True, help="two directions")
    p.add_argument("--uneven", action="store_true", help="random lengths in 1..time (torch side packs them)")
    p.add_argument("--repeats", type=int, default=7, help="timed runs of each model; the median is reported")
    p.add_argument("--warmup", type=int, default=1, help="untimed runs of each model first")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    p.add_argument("--seed", type=int, default=0, help="seed for weights and data")
    return p.parse_args(argv)


def step_scratch(model: ScratchLSTM, x: torch.Tensor, lengths) -> torch.Tensor:
    """One forward+backward of ScratchLSTM; returns the output for the agreement check."""
    model.zero_grad()
    out, (h_n, c_n) = model(x, lengths)  # (batch, time, n_dir * n_hidden)
    (out.sum() + h_n.sum() + c_n.sum()).backward()
    return out.detach()


def step_torch(model: nn.LSTM, x: torch.Tensor, lengths) -> torch.Tensor:
    """One forward+backward of torch.nn.LSTM, through pack_padded_sequence when lengths are given."""
    model.zero_grad()
    if lengths is None:
        out, (h_n, c_n) = model(x)
    else:
        packed = pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
        out, (h_n, c_n) = model(packed)
        out, _ = pad_packed_sequence(out, batch_first=True, total_length=x.shape[1])
    (out.sum() + h_n.sum() + c_n.sum()).backward()
    return out.detach()


def timed(fn, *args) -> float:
    """Seconds one call of fn(*args) takes."""
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def main(argv=None) -> None:
    """Build both models with the same weights, check they agree, then time them alternately."""
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    ref = nn.LSTM(args.n_input, args.n_hidden, args.n_layers, batch_first=True, bidirectional=args.bidirectional)
    ours = ScratchLSTM(args.n_input, args.n_hidden, args.n_layers, args.bidirectional)
    copy_from_torch(ours, ref)
    x = torch.randn(args.batch, args.time, args.n_input)  # (batch, time, n_input)
    lengths = torch.randint(1, args.time + 1, (args.batch,)) if args.uneven else None

    diff = (step_scratch(ours, x, lengths) - step_torch(ref, x, lengths)).abs().max().item()
    for _ in range(args.warmup):
        step_scratch(ours, x, lengths), step_torch(ref, x, lengths)
    t_scratch, t_torch = [], []
    for _ in range(args.repeats):  # alternate, so both see the same machine load
        t_scratch.append(timed(step_scratch, ours, x, lengths))
        t_torch.append(timed(step_torch, ref, x, lengths))

    m_scratch, m_torch = statistics.median(t_scratch), statistics.median(t_torch)
    print(f"batch {args.batch}, time {args.time}, input {args.n_input}, hidden {args.n_hidden}, "
          f"layers {args.n_layers}, {'bi' if args.bidirectional else 'uni'}directional, "
          f"{'uneven' if args.uneven else 'full'} lengths, {args.threads} threads, {args.repeats} runs each")
    print(f"max |output difference|      {diff:.1e}")
    print(f"ScratchLSTM    forward+backward  median {1e3 * m_scratch:8.1f} ms  "
          f"(min {1e3 * min(t_scratch):.1f}, max {1e3 * max(t_scratch):.1f})")
    print(f"torch.nn.LSTM  forward+backward  median {1e3 * m_torch:8.1f} ms  "
          f"(min {1e3 * min(t_torch):.1f}, max {1e3 * max(t_torch):.1f})")
    print(f"ratio ScratchLSTM / torch.nn.LSTM  {m_scratch / m_torch:.2f}x")


if __name__ == "__main__":
    main()
