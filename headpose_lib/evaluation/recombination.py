"""Recombining the span predictions the paper's way (section 7) and ours, and what the difference does to Table 1.

The paper presents an utterance to the network and "each resulting motion coefficient has 1 to k values, of
which we take the mean": windows side by side, hop = n_steps, so a frame averages at most k predictions.
`windows.predict_utterance` slides its windows by the training hop unless told otherwise (16 of 64 steps in
the notebooks, so up to 4k predictions a frame; 12 of 129 in the paper run, up to 11k), and the mean of more
predictions that disagree is smoother. `paper_predict` predicts the paper's way, with the same functions and
hop = n_steps: only the last window, aligned to the end of the utterance, overlaps the one before it, so the
frames of that overlap get up to 2k values. `compare` puts the two side by side on the same utterances.
They do not give the same statistics (ours is markedly smoother: notebook 05 measures by how much), so the
tables use the paper's: `scoring.model_predictor` and `headpose predict` put the windows side by side unless
given another hop (hop=cfg.hop is ours, the training stride).

Table 1's statistic is the median over utterances of the largest |delta| each reaches, so one jump an utterance
sets a cell. Side by side, the prediction jumps where one window ends and the next begins, restarting from
nothing it has heard: `seam_peaks` says how often an utterance's largest |delta 2| lies at such a seam.
`whole_predict` has none: the network reads the whole utterance as one window, longer than any it trained on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from headpose_lib.core.errors import HeadposeError
from headpose_lib.corpus import stats
from headpose_lib.models.windows import WindowConfig, predict_utterance, window_starts

__all__ = ["compare", "paper_hop", "paper_predict", "seam_peaks", "whole_predict"]


def paper_hop(cfg: WindowConfig) -> int:
    """The paper's stride between inference windows: a whole window, n_steps."""
    return cfg.n_steps


def paper_predict(model, features: np.ndarray, cfg: WindowConfig) -> tuple[np.ndarray, dict]:
    """The mean trajectory (T, 3) of windows side by side (1 to k values a frame), and predict_utterance's rest."""
    return predict_utterance(model, features, cfg, paper_hop(cfg))


def compare(model, features: Sequence[np.ndarray], cfg: WindowConfig, hop: int | None = None) -> dict:
    """Table 1 cells of the paper's recombination and ours (windows `hop` apart) on the same utterances, and their ratio."""
    # ratio: ours / the paper's per delta and axis (2, 3), below 1 where averaging more predictions smooths;
    # per frame: the mean and the largest number of predictions a frame averages, each way
    if not len(features):
        raise HeadposeError(None, "compare needs the features of at least one utterance")
    out = {}
    for name, h in (("ours", hop), ("paper", paper_hop(cfg))):
        runs = [predict_utterance(model, f, cfg, h) for f in features]  # (T, 3) and the rest, each
        counts = np.concatenate([extra["count"] for _, extra in runs])  # (sum T,)
        out[name] = stats.table1({name: [mean for mean, _ in runs]})[name]
        out[f"{name} per frame"] = {"mean": float(counts.mean()), "max": int(counts.max())}
    out["ratio"] = np.array([np.divide(out["ours"][d], out["paper"][d]) for d in ("delta1", "delta2")])  # (2, 3)
    return out


def whole_predict(model, features: np.ndarray, cfg: WindowConfig) -> np.ndarray:
    """The mean trajectory (T, 3) of one pass over the whole utterance: every step's span, no seams."""
    x, n_frames = torch.from_numpy(np.asarray(features, np.float32))[None], len(features)  # (1, T, 40)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            out = model(x)[0].cpu().numpy().astype(np.float64)  # (T, k, 3)
    finally:
        model.train(was_training)
    frame = np.arange(n_frames)[:, None] + cfg.offsets()  # (T, k): the frame each prediction lands on
    valid = (frame >= 0) & (frame < n_frames)
    count = np.bincount(frame[valid], minlength=n_frames)  # (T,), at least 1: the centred offset lands on every frame
    total = np.stack([np.bincount(frame[valid], out[..., a][valid], minlength=n_frames) for a in range(3)], 1)  # (T, 3)
    return (total / count[:, None]).astype(np.float32)


def seam_peaks(pred: np.ndarray, cfg: WindowConfig, hop: int | None = None) -> tuple[np.ndarray, float]:
    """Whether each axis's largest |delta 2| lies at a seam between windows, (3,) bool, and the share of frames there."""
    # at a seam: within k // 2 + 1 frames of where a window `hop` after the one before it begins (the paper's hop
    # by default), as far as the two windows' spans mix and a delta 2 centred next to them reads them; the share
    # of frames there is what chance would give
    if len(pred) < 3:
        raise HeadposeError(None, f"seam_peaks needs at least 3 frames, got {len(pred)}")
    starts = window_starts(len(pred), cfg, paper_hop(cfg) if hop is None else hop)
    d2 = np.abs(np.diff(np.asarray(pred), 2, axis=0))  # (T - 2, 3), delta 2 centred on frames 1 .. T - 2
    frame = np.arange(1, len(pred) - 1)  # (T - 2,)
    near = np.zeros(len(frame), bool)
    for s in starts[1:]:
        near |= np.abs(frame - s) <= cfg.span_k // 2 + 1
    return near[d2.argmax(0)], float(near.mean())
