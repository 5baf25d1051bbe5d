"""Where the CVAE's smoothness comes from (issue 14's diagnosis): the same trained decoder, sampled five ways.

Notebook 07's speaker CVAE at its defaults (trained if missing) is sampled on the speaker test utterances. On
the quick corpus its speed stays at 0.2-0.4 of the truth's whichever way it is sampled, so the decoder itself
moves slowly, beyond what averaging the spans explains. The five ways:
- `paper`: one z per utterance for every window, windows side by side, the mean of the k span predictions;
- `sliding`: the same with windows the training stride apart (more predictions averaged per frame);
- `z per window`: a new z for every window, side by side;
- `centre only`: one z per utterance, only each step's own frame (offset 0), so nothing is averaged;
- `z per window, centre only`: both.
Each is scored against the generator's true alternatives of the same utterances: delta 1 and delta 2 (Table 1
cells, mean over the cells of sample / true alternative), speed in deg/s, the share of power above 2 Hz, the
spread across samples over the true spread, and the spread within a sample (its own mean removed) over the
true alternatives'. What moves a figure towards 1 is where the smoothness comes from; what does not, is not.
Candidates that need training again (the KL weight, the decoder's size, a bigger z) are not run here.

    OMP_NUM_THREADS=2 .venv/bin/python bench/bench_cvae_smoothness.py
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from headpose_lib.core.paths import REPO_ROOT
from headpose_lib.corpus import stats
from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.evaluation import figures, metrics
from headpose_lib.features.store import ensure_features
from headpose_lib.models import cvae, windows
from headpose_lib.synthetic import truth
from headpose_lib.training import cache
from headpose_lib.training.protocol import TrainConfig

VARIANTS = ("paper", "sliding", "z per window", "centre only", "z per window, centre only")


def sample(model, features: np.ndarray, cfg: windows.WindowConfig, variant: str, n_samples: int, seed: int) -> np.ndarray:
    """n_samples trajectories (S, T, 3) of one utterance, sampled as `variant` says."""
    hop = cfg.hop if variant == "sliding" else cfg.n_steps
    starts = windows.window_starts(len(features), cfg, hop)
    x = torch.from_numpy(windows.gather_windows(np.asarray(features, np.float32), starts, cfg))  # (W, n, 40)
    g = torch.Generator().manual_seed(seed)
    out = []
    with torch.no_grad():
        for _ in range(n_samples):
            per_window = variant.startswith("z per window")
            z = torch.randn(len(starts) if per_window else 1, model.config.n_latent, generator=g)  # (W or 1, L)
            spans = model.decode(x, z.expand(len(starts), -1)).numpy()                           # (W, n, k, 3)
            if variant.endswith("centre only"):
                c = (cfg.span_k - 1) // 2  # the span index of offset 0
                one = windows.WindowConfig(n_steps=cfg.n_steps, span_k=1, hop=cfg.hop)
                out.append(windows.reconstruct(spans[:, :, c:c + 1], starts, len(features), one)[0])
            else:
                out.append(windows.reconstruct(spans, starts, len(features), cfg)[0])
    return np.stack(out)  # (S, T, 3)


def within(tracks) -> float:
    """Mean over tracks and axes of the standard deviation over time, each track's own mean removed."""
    return float(np.mean([np.std(t - t.mean(0), axis=0).mean() for t in tracks]))


def cells(tracks) -> np.ndarray:
    """The Table 1 cells (delta 1 and 2 by axis, (2, 3)) of a set of tracks, pooled as one group."""
    t = stats.table1({"speaker_A": tracks})["speaker_A"]
    return np.array([t["delta1"], t["delta2"]], dtype=float)


def speed(tracks, deg: np.ndarray) -> float:
    """Mean angular speed in deg/s of normalised tracks (T, 3), deg the degrees per normalised unit (3,)."""
    return float(np.mean([np.linalg.norm(metrics.velocity(t * deg), axis=1).mean() for t in tracks]))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", default=str(REPO_ROOT / "data" / "synthetic"))
    p.add_argument("--samples", type=int, default=4)
    p.add_argument("--alternatives", type=int, default=8)
    args = p.parse_args(argv)
    torch.set_num_threads(2)
    corpus = load_corpus(args.corpus)
    prepared, store, split = ensure_prepared(args.corpus), ensure_features(args.corpus), ensure_splits(args.corpus)
    wcfg = windows.WindowConfig(n_steps=64, span_k=9, hop=8)  # notebook 07's defaults
    mcfg = cvae.CVAEConfig(n_latent=3, n_hidden=32, n_layers=2, n_encoder_hidden=32, span_k=9)
    model, _ = cache.ensure_cvae(args.corpus, "speaker_AB", wcfg, mcfg, TrainConfig(patience=2, max_epochs=8, seed=0),
                                 32, 1.0, progress=False)
    test = split.of("test", "speaker")
    alts = truth.alternatives_by_utterance(corpus, prepared, test, "speaker", args.alternatives)  # utt_id -> (K, T, 3)
    deg = prepared.std  # (3,) degrees per normalised unit
    true = [alts[u.utt_id][0] for u in test]
    ref = cells(true)  # the true alternatives' Table 1 cells (2, 3)
    spec_true = figures.power_spectrum([t * deg for t in true])
    fast_true = figures.energy_above(*spec_true, 2.0).mean()
    spread_true = np.mean([metrics.pairwise_distance(alts[u.utt_id]) for u in test])
    within_true = within(true)
    speed_true = speed(true, deg)
    print(f"{len(test)} speaker test utterances, {args.samples} samples each, {args.alternatives} true alternatives")
    print(f"{'variant':<27} {'delta1':>7} {'delta2':>7} {'speed':>7} {'>2 Hz':>7} {'spread':>7} {'within':>7}   (each / truth)")
    for variant in VARIANTS:
        smp = [sample(model, store.utterance(u), wcfg, variant, args.samples, 7 + i) for i, u in enumerate(test)]
        first = [s[0] for s in smp]
        r = cells(first) / ref  # (delta, axis)
        fast = figures.energy_above(*figures.power_spectrum([t * deg for t in first]), 2.0).mean()
        spread = np.mean([metrics.pairwise_distance(s) for s in smp]) / spread_true
        print(f"{variant:<27} {r[0].mean():7.2f} {r[1].mean():7.2f} {speed(first, deg) / speed_true:7.2f} "
              f"{fast / fast_true:7.2f} {spread:7.2f} {within(first) / within_true:7.2f}")


if __name__ == "__main__":
    main()
