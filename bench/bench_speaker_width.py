"""Issue 12's speaker goals against the speaker BLSTM's width and batch, at the paper's scale: does either get closer?

`make paper` trains the speaker BLSTMs with 64 units per direction in batches of 128 (REPORT.md says why); at 32
and 64 units they stay at 1.13-1.20 times the best achievable error, against the goal of 1.1. This bench trains
the paper-scale speaker BLSTM of each setup given at another width or batch, with everything else as `make paper`
sets it (the same window, hop, bfloat16 and the full protocol, `paper.train_model`), and scores it as results/paper/ scores its models
(`paper_eval.score_model`): test MSE over the floor, over the floor blind to the yaw bob's side, after the
first window and blind to it, and the delta-statistics cells within 25% of the conditional mean's (REPORT's
goal, against results.json's conditional-mean Table, 16 alternatives). It prints one line per model; the
committed 64-unit models' figures are in REPORT.md. The models land in the paper corpus's checkpoint cache,
so a rerun only scores them, and `make paper` with the same width finds them there.

    OMP_NUM_THREADS=2 .venv/bin/python bench/bench_speaker_width.py --hidden 128 --setups speaker_A   # about 35 min a model
    OMP_NUM_THREADS=2 .venv/bin/python bench/bench_speaker_width.py --hidden 64 --batch 32 --setups speaker_A
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

from headpose_lib.app import paper, paper_eval
from headpose_lib.core.paths import REPO_ROOT
from headpose_lib.corpus import stats
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.evaluation import sampling
from headpose_lib.features.store import ensure_features


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", default=str(REPO_ROOT / "data" / "paper"))
    p.add_argument("--hidden", type=int, default=128, help="units per direction and layer of the speaker BLSTMs")
    p.add_argument("--batch", type=int, default=paper.PaperConfig().batch_size, help="windows per batch")
    p.add_argument("--setups", nargs="*", default=["speaker_A", "speaker_B"])
    args = p.parse_args(argv)
    root = paper.ensure_paper_corpus(args.corpus)
    prepared, store, split = ensure_prepared(root), ensure_features(root), ensure_splits(root)
    cfg = replace(paper.PaperConfig(), speaker_blstm_hidden=args.hidden, batch_size=args.batch)
    mean = json.loads((paper.RESULTS / "results.json").read_text())["evaluation"]["tables"]["test_conditional_mean"]
    for setup in args.setups:
        if not paper.is_speaker_blstm("blstm", setup):
            raise SystemExit(f"{setup} is not a speaker setup of Table 2")
        t0 = time.perf_counter()
        _, ckpt = paper.train_model(root, "blstm", setup, cfg, progress=False)
        wall = time.perf_counter() - t0
        s = paper_eval.score_model(root, prepared, store, split, "blstm", setup, ckpt["path"], cfg)
        after = s["over_floor_by_part"]["after it"]
        ratios = {g: stats.ratio_table({**mean, g: v["table"]}, mean)[stats.GROUPS.index(g)]  # (2 deltas, 3 axes)
                  for g, v in s["groups"].items()}
        h = ckpt["history"]
        val = [r["val_loss"] for r in h]
        print(f"{setup} at {args.hidden} units, batch {args.batch}: {len(h)} epochs, best val {min(val):.4f} "
              f"({sum(r['seconds'] for r in h) / 60:.1f} min of epochs, {wall / 60:.1f} min in this process); "
              f"validation losses {' '.join(f'{v:.4f}' for v in val)}; test MSE / floor "
              f"{s['over_floor']:.3f} [{s['over_floor_ci'][0]:.3f}, {s['over_floor_ci'][1]:.3f}], blind to the bob's side "
              f"{s['over_floor_blind_to_bob_side']:.3f}, after the first window and blind to it "
              f"{after['over_floor_blind_to_bob_side']:.3f}; cells within 25% of the conditional mean's "
              + ", ".join(f"{g} {sampling.cells_within(r)} of 6 ({' '.join(f'{x:.2f}' for x in r.ravel())})"
                         for g, r in ratios.items()),
              flush=True)


if __name__ == "__main__":
    main()
