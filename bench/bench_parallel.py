"""Notebook 07's CVAE trainings: one thread or two for one run, and two runs at once against one after the other.

Each repeat trains, from scratch in a scratch copy of the corpus (its features and prepared poses copied, its
BLSTM checkpoints copied too so that our CVAE's mean path loads): (1) the paper's speaker_AB CVAE at notebook
07's sizes on one torch thread, (2) the same on two, (3) the paper's speaker_AB and listener_AB CVAEs one after
the other on two threads, and (4) the same two at once through `parallel.ensure_all` (two workers, one thread
each), as notebook 07 trains them. It prints every run's
seconds and the medians, and the ratios (1)/(2) and (3)/(4) of the medians.

    .venv/bin/python bench/bench_parallel.py --repeats 3
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from functools import partial
from pathlib import Path

import torch

from headpose_lib.core.paths import corpus_dir
from headpose_lib.evaluation import scoring
from headpose_lib.training import parallel


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--corpus", default=None, help="corpus folder (default: $HEADPOSE_CORPUS or data/synthetic)")
    p.add_argument("--repeats", type=int, default=3, help="repeats of each measurement")
    return p.parse_args(argv)


def scratch_copy(src: Path, dst: Path, leave_out: tuple[str, ...] = ("cvae", "sequence_cvae")) -> Path:
    """The corpus at dst: sessions and truth linked, derived/ copied but for the folders named in leave_out (by
    default the CVAEs: features, poses, splits and BLSTMs are copied)."""
    dst.mkdir(parents=True)
    for name in ("sessions", "truth"):
        (dst / name).symlink_to(src / name)
    shutil.copy(src / "corpus.json", dst / "corpus.json")
    shutil.copytree(src / "derived", dst / "derived", ignore=shutil.ignore_patterns(*leave_out))
    return dst


def timed(f) -> float:
    """Seconds of one call."""
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def main(argv=None) -> None:
    args = parse_args(argv)
    src = corpus_dir(args.corpus)
    sz = scoring.Sizes()  # notebook 07's defaults
    runs = {"one run, 1 thread": [], "one run, 2 threads": [], "two runs in turn, 2 threads": [],
            "two runs at once, 1 thread each": []}
    for r in range(args.repeats):
        for name in runs:
            with tempfile.TemporaryDirectory() as tmp:
                corpus = str(scratch_copy(src, Path(tmp) / "corpus"))
                if name.startswith("one run"):
                    torch.set_num_threads(1 if "1 thread" in name else 2)
                    secs = timed(lambda: scoring.ensure_cvae(corpus, "speaker_AB", sz, progress=False))
                elif "in turn" in name:
                    torch.set_num_threads(2)
                    secs = timed(lambda: [scoring.ensure_cvae(corpus, s, sz, progress=False)
                                          for s in ("speaker_AB", "listener_AB")])
                else:
                    secs = timed(lambda: parallel.ensure_all([partial(scoring.ensure_cvae, corpus, s, sz, False)
                                                              for s in ("speaker_AB", "listener_AB")], workers=2))
            runs[name].append(secs)
            print(f"repeat {r + 1}: {name}: {secs:.1f} s", flush=True)
    med = {k: statistics.median(v) for k, v in runs.items()}
    print()
    for k, v in med.items():
        print(f"{k:<34} median {v:6.1f} s  (runs {', '.join(f'{s:.1f}' for s in runs[k])})")
    print(f"a second thread for one run: {med['one run, 1 thread'] / med['one run, 2 threads']:.2f}x faster")
    print(f"two runs at once against in turn: {med['two runs in turn, 2 threads'] / med['two runs at once, 1 thread each']:.2f}x faster")


if __name__ == "__main__":
    main()
