"""The paper run's models at its sizes on two CPU cores: two at once, one after the other, or each on two processes.

Each repeat trains two of `headpose paper`'s models (`experiment.paper_run.train_model`, the run's own code and
`PaperConfig` sizes, capped at a few epochs) from scratch in a scratch copy of the corpus, three ways: one after
the other in this process on two torch threads (`headpose paper`), both at once through
`training.parallel.ensure_all` (two worker processes of one thread each, `headpose paper --jobs 2`), and one after
the other, each on two processes of one thread under DistributedDataParallel (`training.distributed.spawn`, as
`torchrun --nproc_per_node=2 ... paper` trains). The ways alternate so that a busy machine slows them alike. It
prints every repeat's seconds, the medians and each way's ratio to the first. The default pair is the two
single-actor speaker BLSTMs (64 units per direction each), alike in cost, so that neither worker waits long for
the other.

    .venv/bin/python bench/bench_paper_jobs.py --repeats 3
    .venv/bin/python bench/bench_paper_jobs.py --models prior_motion/speaker_A cvae/speaker_AB --epochs 1
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import replace
from functools import partial
from pathlib import Path

import torch

from bench_parallel import scratch_copy
from headpose_lib.core.paths import corpus_dir
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.experiment.paper_run import PaperConfig, train_model
from headpose_lib.features.store import ensure_features
from headpose_lib.training import distributed, parallel


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--corpus", default=None, help="corpus folder (default: $HEADPOSE_CORPUS or data/synthetic)")
    p.add_argument("--models", nargs=2, default=["blstm/speaker_A", "blstm/speaker_B"], metavar="FAMILY/SETUP",
                   help="the two models trained (default: %(default)s)")
    p.add_argument("--epochs", type=int, default=2, help="epochs of each training (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=3, help="repeats of each way (default: %(default)s)")
    return p.parse_args(argv)


def train_quietly(corpus: str, family: str, setup: str, cfg: PaperConfig) -> None:
    """One model trained into the corpus's checkpoint cache (on every rank of a process group)."""
    train_model(corpus, family, setup, cfg, progress=False)


def main(argv=None) -> None:
    args = parse_args(argv)
    src = corpus_dir(args.corpus)
    ensure_prepared(src), ensure_features(src), ensure_splits(src)  # once, outside the timings
    cfg = replace(PaperConfig(), max_epochs=args.epochs)
    models = [tuple(m.split("/", 1)) for m in args.models]
    turn, once, ddp = "in turn, 2 threads", "at once, 1 thread each", "in turn, 2 processes each"
    runs = {turn: [], once: [], ddp: []}
    for r in range(args.repeats):
        for name in runs:
            with tempfile.TemporaryDirectory() as tmp:
                corpus = str(scratch_copy(src, Path(tmp) / "corpus", leave_out=("checkpoints",)))  # no models
                t = time.perf_counter()
                if name == turn:
                    torch.set_num_threads(2)
                    for family, setup in models:
                        train_model(corpus, family, setup, cfg, progress=False)
                elif name == once:
                    parallel.ensure_all([partial(train_model, corpus, f, s, cfg, False) for f, s in models], workers=2)
                else:
                    for family, setup in models:
                        distributed.spawn(2, train_quietly, corpus, family, setup, cfg)
                runs[name].append(time.perf_counter() - t)
            print(f"repeat {r + 1}: {name}: {runs[name][-1]:.1f} s", flush=True)
    med = {k: statistics.median(v) for k, v in runs.items()}
    print(f"\n{' and '.join(args.models)}, {args.epochs} epochs each, paper sizes, corpus {src.name}")
    for k, v in med.items():
        print(f"{k:<26} median {v:7.1f} s  (runs {', '.join(f'{s:.1f}' for s in runs[k])})")
    for k in (once, ddp):
        print(f"{k} against {turn}: {med[turn] / med[k]:.2f}x faster")


if __name__ == "__main__":
    main()
