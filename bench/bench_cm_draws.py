"""How the conditional mean's delta statistics depend on K, the number of true alternatives averaged (issue 12).

Issue 12's second goal reads the speaker BLSTM's delta statistics against the generator's conditional mean
E[motion | speech]. results/paper/ estimates that mean by the mean of K = 16 true alternatives, which keeps
1/K of the variance the speech leaves open; the Table 1 statistic, a median of per-utterance extremes, is
pushed up by that leftover noise. This bench draws the paper corpus's speaker test utterances' alternatives
once (K_max of them, and the same draws with the yaw bob's sides swapped, `truth.parity_blind`) and prints,
for K = 4 ... K_max, the conditional mean's 12 speaker cells, the shipped speaker BLSTMs' cells over them,
and how many lie within 25%, for the conditional mean and for the one blind to the bob's side:

    OMP_NUM_THREADS=2 .venv/bin/python bench/bench_cm_draws.py            # K up to 64: about 4 min
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from headpose_lib.app import paper
from headpose_lib.core.paths import REPO_ROOT
from headpose_lib.corpus import stats
from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.models.registry import setup_utterances
from headpose_lib.synthetic import truth


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", default=str(REPO_ROOT / "data" / "paper"))
    ap.add_argument("--k-max", type=int, default=64, help="most alternatives averaged")
    args = ap.parse_args()
    t0 = time.perf_counter()
    corpus, prepared, split = load_corpus(args.corpus), ensure_prepared(args.corpus), ensure_splits(args.corpus)
    res = paper.load_results()
    ks = [k for k in (4, 8, 16, 32, 64, 128, 256) if k <= args.k_max]
    within = {(k, kind): 0 for k in ks for kind in ("conditional mean", "blind to the bob's side")}
    for g in ("speaker_A", "speaker_B"):
        test = [u for u in setup_utterances(split.of("test"), g) if prepared.usable(u, "speaker")]
        a = truth.alternatives_by_utterance(corpus, prepared, test, "speaker", args.k_max)
        b = truth.alternatives_by_utterance(corpus, prepared, test, "speaker", args.k_max, bob_phase=1)
        model = np.array([res["models"][f"blstm/{g}"]["test"]["groups"][g]["table"][d] for d in ("delta1", "delta2")])
        print(f"{g}: {len(test)} test utterances; blstm/{g} cells (delta1 x y z, delta2 x y z) {np.round(model, 3).tolist()}")
        for k in ks:
            for kind, draws in (("conditional mean", {u.utt_id: a[u.utt_id][:k] for u in test}),
                                ("blind to the bob's side", {u.utt_id: 0.5 * (a[u.utt_id][:k] + b[u.utt_id][:k]) for u in test})):
                t = stats.table1({g: [draws[u.utt_id].mean(0) for u in test]})[g]
                cm = np.array([t["delta1"], t["delta2"]])
                r = model / cm
                n = int((np.abs(r - 1) <= 0.25).sum())
                within[(k, kind)] += n
                print(f"  K = {k:3d} {kind:<24} cells {np.round(cm, 3).tolist()}  blstm / it {np.round(r, 2).tolist()}  "
                      f"within 25%: {n}/6")
    blind = "blind to the bob's side"
    print("speaker cells within 25% (of 12): " + "; ".join(
        f"K = {k}: {within[(k, 'conditional mean')]} of the conditional mean's, {within[(k, blind)]} {blind}" for k in ks))
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
