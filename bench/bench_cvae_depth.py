"""The paper's CVAE (Table 4) with another decoder depth, at the paper's scale: its training time and its figures.

The paper says only that the CVAE's encoder and decoder are BLSTMs (section 4.3), not how deep. Three quarters
of a CVAE training step is its LSTM layers (`bench_cvae_batch.py --profile`), so one decoder layer fewer should
cut the step by about a third. This bench trains the CVAE of each setup given with `--layers` decoder layers and
everything else as `make paper` sets it (`paper.train_model`: window, hop, batch, bfloat16, the full protocol),
scores it as results/paper/ scores its models (`paper_eval.score_model`), and prints one line per model beside
the committed model's figures: epochs, minutes of epochs, best validation loss, one sample's and the mean of 16
samples' test MSE over the floor, the cells of its Table within 25% of the true alternatives' (issue 14), and the
spread across samples over the true spread. Its measurements chose `make paper`'s depths, 2 decoder layers for
the speaker CVAE and 1 for the listener's (REPORT.md). The models land in the paper corpus's checkpoint cache,
so a rerun only scores them, and a `make paper` with the same depth finds them.

    OMP_NUM_THREADS=2 .venv/bin/python bench/bench_cvae_depth.py --layers 1 --setups listener_AB   # about 25 min
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from headpose_lib.app import paper, paper_eval
from headpose_lib.core.paths import REPO_ROOT
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.evaluation import sampling
from headpose_lib.features.store import ensure_features
from headpose_lib.models import cvae


def figures(test: dict, true: dict) -> str:
    """A scored CVAE's MSE over the floor (one sample, mean of samples), cells within 25% of the truth's, spread."""
    ratios = np.stack([np.array([v["table"]["delta1"], v["table"]["delta2"]])
                       / np.array([true[g]["delta1"], true[g]["delta2"]]) for g, v in test["groups"].items()])
    spread = np.mean([v["spread_over_true"] for v in test["groups"].values()])
    return (f"one sample {test['over_floor']:.2f} [{test['over_floor_ci'][0]:.2f}, {test['over_floor_ci'][1]:.2f}], "
            f"mean of {test['mean_of_samples']['n_samples']} {test['mean_of_samples']['over_floor']:.2f} times the "
            f"floor; {sampling.cells_within(ratios)} of {ratios.size} cells within 25% of the true alternatives' "
            f"(median ratio {np.median(ratios):.2f}); spread {spread:.2f} of the true")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", default=str(REPO_ROOT / "data" / "paper"))
    p.add_argument("--layers", type=int, default=1, help="decoder BLSTM layers")
    p.add_argument("--setups", nargs="*", default=list(cvae.SETUPS))
    args = p.parse_args(argv)
    root = paper.ensure_paper_corpus(args.corpus)
    prepared, store, split = ensure_prepared(root), ensure_features(root), ensure_splits(root)
    cfg = replace(paper.PaperConfig(), n_layers=args.layers,  # of the models here, the CVAEs alone read them
                  listener_cvae_layers=args.layers)
    res = paper.load_results()
    true = res["evaluation"]["tables"]["test_true_alternative"]
    for setup in args.setups:
        t0 = time.perf_counter()
        _, ckpt = paper.train_model(root, "cvae", setup, cfg, progress=False)
        wall = time.perf_counter() - t0
        s = paper_eval.score_model(root, prepared, store, split, "cvae", setup, ckpt["path"], cfg)
        h, old = ckpt["history"], res["models"][f"cvae/{setup}"]
        old_layers = old["settings"].get("listener_cvae_layers", old["settings"]["n_layers"])
        print(f"cvae/{setup} with {args.layers} decoder layers: {len(h)} epochs, "
              f"{sum(r['seconds'] for r in h) / 60:.1f} min of epochs ({wall / 60:.1f} min in this process), best val "
              f"{min(r['val_loss'] for r in h):.4f}; {figures(s, true)}. Committed ({old_layers} decoder "
              f"layers): {old['epochs']} epochs, {old['train_seconds'] / 60:.1f} min, best val "
              f"{old['best_val_loss']:.4f}; {figures(old['test'], true)}", flush=True)


if __name__ == "__main__":
    main()
