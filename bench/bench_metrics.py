"""Seconds per DTW distance of two 600-frame tracks (10 s at 59.94 fps), unbanded and with a 30-frame band.

Notebook 08 computes one per test utterance and row; the unit tests check the distance, this times it. The median
of --repeats calls is printed, with the fastest and slowest.

    .venv/bin/python bench/bench_metrics.py
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from headpose_lib.evaluation import metrics


def main(argv=None) -> None:
    """Time dtw_distance on random tracks of --frames frames."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=600, help="frames per track")
    p.add_argument("--repeats", type=int, default=7, help="timed calls of each; the median is reported")
    args = p.parse_args(argv)
    rng = np.random.default_rng(11)
    a, b = rng.normal(size=(args.frames, 3)), rng.normal(size=(args.frames, 3))
    metrics.dtw_distance(a, b)  # untimed first call
    for band in (None, 30):
        t = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            metrics.dtw_distance(a, b, band=band)
            t.append(time.perf_counter() - start)
        print(f"dtw_distance, {args.frames} frames, band {band or 'none':>4}: median {statistics.median(t) * 1e3:.1f} ms "
              f"({min(t) * 1e3:.1f} .. {max(t) * 1e3:.1f})")


if __name__ == "__main__":
    main()
