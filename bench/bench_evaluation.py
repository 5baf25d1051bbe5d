"""Seconds to evaluate every model and baseline on the test split: notebook 08's metric suite on its own.

The target: under 2 minutes on the 2-core machine for the CI profile (the quick corpus). One run is the whole
of what the notebook times: building the test set (with the generator's K alternatives per utterance on a
synthetic corpus) and `evaluation.evaluate` (every row's predictions, the mismatched-partner predictions and
every metric). The models are the notebooks' defaults, trained first if the cache lacks them (not timed).
The median of --repeats runs is printed, with the fastest and slowest.

    .venv/bin/python bench/bench_evaluation.py
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.evaluation import scoring as ev
from headpose_lib.features.store import ensure_features
from headpose_lib.synthetic.generator import ensure_corpus


def main(argv=None) -> None:
    """Time the evaluation pass and print the median."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--corpus", default=None, help="corpus folder (default: $HEADPOSE_CORPUS or data/synthetic)")
    p.add_argument("--repeats", type=int, default=3, help="timed runs; the median is reported")
    p.add_argument("--samples", type=int, default=4, help="CVAE samples per utterance (notebook 08's default)")
    p.add_argument("--alternatives", type=int, default=8, help="generator alternatives per utterance")
    args = p.parse_args(argv)
    torch.set_num_threads(2)
    ensure_corpus(args.corpus)  # the default synthetic corpus is generated if missing
    corpus, prepared = load_corpus(args.corpus), ensure_prepared(args.corpus)
    store, split = ensure_features(args.corpus), ensure_splits(args.corpus)
    models = ev.ensure_models(args.corpus, ev.Sizes())
    train, test_u = split.of("train"), split.of("test")
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        rows_from = ev.predictors(models, prepared, store, train, args.samples)
        test = ev.build_test_set(corpus, prepared, store, test_u, args.alternatives)
        ev.evaluate(rows_from, test)
        times.append(time.perf_counter() - t0)
    print(f"{len(test_u)} test utterances, {len(rows_from)} rows, {args.samples} CVAE samples, "
          f"{args.alternatives if corpus.synthetic else 0} alternatives: median {statistics.median(times):.1f} s "
          f"(min {min(times):.1f}, max {max(times):.1f}) over {args.repeats} runs")


if __name__ == "__main__":
    main()
