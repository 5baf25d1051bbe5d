"""Listener coupling to the speaker's prosody, and the two examples of the paper's section 6 argument.

Coupling: does a listener's nod follow the speaker's prosodic events, and how late? `lagged_xcorr` gives
the normalised cross-correlation at each lag; `coupling_score` its peak over the lags at which the listener
follows. Section 6 (paper): "a phase shift would affect MSE, but not necessarily the plausibility of the
motion" (`phase_shift`: the shifted copy keeps every delta statistic) and "CCA on the X, Y, Z rotations
would show strong correlation for head shake against head nod at the same phase and frequency" (`cca_first`).
"""

from __future__ import annotations

import numpy as np

from headpose_lib.core.conventions import FPS

__all__ = ["cca_first", "coupling_score", "lagged_xcorr", "phase_shift", "prosodic_events"]


def _signal(x, name: str, min_len: int = 2) -> np.ndarray:
    """`x` as a float (T,) array, or ValueError naming `name` and the shape it got."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or len(x) < min_len:
        raise ValueError(f"{name} must be a (T,) array with T >= {min_len}, got shape {x.shape}")
    return x


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two equal-length signals; 0 where either does not vary."""
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    return float(np.sum(a * b) / den) if den > 1e-12 else 0.0


def lagged_xcorr(a, b, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Lags (2L + 1,) and the Pearson correlation of a[t] with b[t + lag] over their overlap at each lag."""
    # positive lag k pairs a[t] with b[t + k]: a peak at k > 0 means b follows a by k frames
    a, b = _signal(a, "a"), _signal(b, "b")  # (T,)
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same length, got {len(a)} and {len(b)}")
    if not isinstance(max_lag, (int, np.integer)) or not 0 <= max_lag <= len(a) - 2:
        raise ValueError(f"max_lag must be an int in 0..T-2 ({len(a) - 2}), got {max_lag!r}")
    lags = np.arange(-max_lag, max_lag + 1)  # (2L + 1,)
    n = len(a)
    r = np.array([_pearson(a[:n - k], b[k:]) if k >= 0 else _pearson(a[-k:], b[:n + k]) for k in lags])
    return lags, r  # (2L + 1,), (2L + 1,)


def coupling_score(listener_nod, speaker_events, fps: float = FPS, max_lag_s: float = 1.0) -> tuple[float, float]:
    """Peak correlation of the listener's nod with the speaker's events over lags 0..max_lag_s, and its lag (s)."""
    # only lags at which the listener follows count: a nod before the event cannot be a response to it
    listener_nod, speaker_events = _signal(listener_nod, "listener_nod"), _signal(speaker_events, "speaker_events")
    max_lag = min(round(max_lag_s * fps), len(listener_nod) - 2)
    lags, r = lagged_xcorr(speaker_events, listener_nod, max_lag)  # listener = b follows events = a
    follow = lags >= 0
    k = int(np.argmax(r[follow]))
    return float(r[follow][k]), float(lags[follow][k] / fps)


def prosodic_events(features, smooth: int = 5) -> np.ndarray:
    """Per-frame prosodic event signal (T,): positive part of the rise in mean log energy, smoothed."""
    # our choice: an accent or a phrase onset is a jump in loudness, so take the mean over the 40 log mel bands
    # (a log energy), its frame-to-frame rise, keep only rises (a fall into a pause is not an onset) and
    # smooth with a centred moving average of `smooth` frames so events are not single-frame spikes
    x = np.asarray(features, dtype=float)
    if x.ndim == 2 and x.shape[0] >= 2:
        energy = x.mean(1)  # (T,)
    elif x.ndim == 1 and len(x) >= 2:
        energy = x  # (T,), already an energy
    else:
        raise ValueError(f"features must be (T, n_mels) features or a (T,) energy with T >= 2, got shape {x.shape}")
    if not isinstance(smooth, (int, np.integer)) or smooth < 1:
        raise ValueError(f"smooth must be an int >= 1 frames, got {smooth!r}")
    rise = np.maximum(np.diff(energy, prepend=energy[0]), 0.0)  # (T,), frame 0 has no rise
    return np.convolve(rise, np.ones(smooth) / smooth, mode="same")  # (T,)


def phase_shift(track, shift_frames: int, mode: str = "wrap") -> np.ndarray:
    """Copy of a track (T, ...) delayed by `shift_frames`: out[t] = track[t - shift], wrapped or edge-padded."""
    # "wrap": circular, a permutation of the frames, so pose statistics are exactly the same and each delta
    # sequence changes in one frame only (the seam); "edge": the first (or last) frame is held instead
    x = np.asarray(track, dtype=float)
    if x.ndim < 1 or len(x) < 1:
        raise ValueError(f"track must be a (T, ...) array with T >= 1, got shape {x.shape}")
    if not isinstance(shift_frames, (int, np.integer)):
        raise TypeError(f"shift_frames must be an int, got {shift_frames!r}")
    if mode == "wrap":
        return np.roll(x, shift_frames, axis=0)
    if mode == "edge":
        return x[np.clip(np.arange(len(x)) - shift_frames, 0, len(x) - 1)]
    raise ValueError(f"mode must be 'wrap' or 'edge', got {mode!r}")


def _inv_sqrt(c: np.ndarray) -> np.ndarray:
    """Inverse square root of a symmetric positive definite matrix (p, p)."""
    w, v = np.linalg.eigh(c)
    return (v / np.sqrt(w)) @ v.T  # (p, p)


def _ridged(c: np.ndarray, ridge: float) -> np.ndarray:
    """Covariance (p, p) plus ridge times its mean variance on the diagonal, so a still axis stays invertible."""
    scale = np.trace(c) / len(c) or 1.0  # absolute ridge when nothing varies
    return c + ridge * scale * np.eye(len(c))


def cca_first(a, b, ridge: float = 1e-6) -> float:
    """First canonical correlation between a (T, p) and b (T, q): the largest singular value of Caa^-1/2 Cab Cbb^-1/2."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a = a[:, None] if a.ndim == 1 else a  # a single signal (T,) is one column
    b = b[:, None] if b.ndim == 1 else b
    if a.ndim != 2 or b.ndim != 2 or len(a) != len(b) or len(a) < 2:
        raise ValueError(f"a and b must be (T, p) and (T, q) arrays with the same T >= 2, got {a.shape} and {b.shape}")
    a, b = a - a.mean(0), b - b.mean(0)
    n = len(a)
    caa, cbb, cab = _ridged(a.T @ a / n, ridge), _ridged(b.T @ b / n, ridge), a.T @ b / n  # (p, p), (q, q), (p, q)
    s = np.linalg.svd(_inv_sqrt(caa) @ cab @ _inv_sqrt(cbb), compute_uv=False)  # canonical correlations
    return float(min(s[0], 1.0))
