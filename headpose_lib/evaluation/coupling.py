"""Listener coupling to the speaker's prosody, and the two examples of the paper's section 6 argument.

Coupling: does a listener's nod follow the speaker's cues, and how late? The cue is the event that drives
the generator's listener, a fall into a pause (`pause_falls`, its signal `prosodic_events`). `lagged_xcorr`
gives the normalised cross-correlation at each lag; `coupling_score` its peak over the lags at which the
listener follows; `mean_coupling` that over utterances. It is read "as true": beside the recorded listener's
own value, since a listener that nods at every cue couples more than a real one, not better. Section 6 (paper): "a phase shift would affect MSE, but not necessarily the plausibility of the
motion" (`phase_shift`: the shifted copy keeps every delta statistic) and "CCA on the X, Y, Z rotations
would show strong correlation for head shake against head nod at the same phase and frequency" (`cca_first`).
"""

from __future__ import annotations

import numpy as np

from headpose_lib.core.conventions import FPS
from headpose_lib.core.errors import HeadposeError

__all__ = ["cca_first", "coupling_score", "event_signal", "lagged_xcorr", "mean_coupling", "pause_falls", "phase_shift",
           "prosodic_events"]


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


def _energy(features) -> np.ndarray:
    """The mean over the bands of (T, n_mels) features, or a (T,) energy as it is."""
    x = np.asarray(features, dtype=float)
    if x.ndim == 2 and x.shape[0] >= 2:
        return x.mean(1)  # (T,)
    if x.ndim == 1 and len(x) >= 2:
        return x  # (T,), already an energy
    raise ValueError(f"features must be (T, n_mels) features or a (T,) energy with T >= 2, got shape {x.shape}")


def pause_falls(features, fps: float = FPS, min_pause_s: float = 0.12, min_speech_s: float = 1.0) -> np.ndarray:
    """Frames (n,) where the energy falls into a pause of at least min_pause_s, min_speech_s after the last one."""
    # the listener's cue in the generator (script.backchannel_cues, after Ward and Tsukahara): a phrase-final
    # fall into a pause after at least 1 s of speech. Our reading from the audio alone: the energy (mean log
    # band) is quiet when it lies in the lowest quarter of the range between the signal's quiet and loud ends
    # (its 5th and 95th percentiles, robust to a click or a drop-out); a pause is a quiet run of at least
    # min_pause_s, longer than a stop consonant's closure; the event is its first frame, counted when
    # min_speech_s have passed since the start of the signal or the last event. A pause the signal does not
    # show (at its very end) is no event. A question rise ends in a pause too: the energy cannot tell it from
    # a fall, so these are the detector's false alarms (precision about 0.75 on the generator's corpora).
    energy = _energy(features)  # (T,)
    if not fps > 0:
        raise HeadposeError(None, f"fps must be > 0 frames a second, got {fps!r}")
    for name, v in (("min_pause_s", min_pause_s), ("min_speech_s", min_speech_s)):
        if not 0 <= v < np.inf:
            raise HeadposeError(None, f"{name} must be a duration >= 0 s, got {v!r}")
    lo, hi = np.percentile(energy, [5, 95])
    quiet = np.r_[False, energy < lo + 0.25 * (hi - lo), False]  # (T + 2,), padded so every run has two edges
    edges = np.diff(quiet.astype(np.int8))  # (T + 1,): +1 where a quiet run starts, -1 after it ends
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out, last = [], 0
    for s, e in zip(starts, ends):
        if s > 0 and e - s >= round(min_pause_s * fps) and s - last >= min_speech_s * fps:  # a fall after speech
            out.append(s)
            last = s
    return np.asarray(out, dtype=np.int64)


def event_signal(frames, n_frames: int, smooth: int = 5) -> np.ndarray:
    """Per-frame event signal (n_frames,): a unit impulse at each event frame, smoothed by a centred box."""
    # centred moving average of `smooth` frames so an event is not a single-frame spike and is not delayed
    if not isinstance(smooth, (int, np.integer)) or smooth < 1:
        raise ValueError(f"smooth must be an int >= 1 frames, got {smooth!r}")
    frames = np.asarray(frames, dtype=np.int64)
    if frames.ndim != 1 or np.any((frames < 0) | (frames >= n_frames)):
        raise HeadposeError(None, f"event frames must be a (n,) array of frames in 0..{n_frames - 1}, got {frames}")
    impulses = np.bincount(frames, minlength=n_frames).astype(float)  # (T,)
    return np.convolve(impulses, np.ones(smooth) / smooth, mode="same")  # (T,)


def prosodic_events(features, smooth: int = 5, fps: float = FPS) -> np.ndarray:
    """Per-frame listener cue signal (T,): each fall into a pause (`pause_falls`) as a unit bump of `smooth` frames."""
    energy = _energy(features)  # (T,)
    return event_signal(pause_falls(energy, fps), len(energy), smooth)  # (T,)


def mean_coupling(listener_nods, features, fps: float = FPS, max_lag_s: float = 1.0) -> float:
    """Mean `coupling_score` of listener nod angles (T_i,) with their speakers' cues, over utterances with a cue."""
    # the nod's frame-to-frame movement is what follows a cue: the angle itself carries the slow posture, which
    # correlates with any sparse event train by chance (on the quick corpus the recorded listener's angle gave
    # 0.10 with its own speaker's cues and 0.08 with another utterance's; its movement 0.25 and 0.12). An
    # utterance without a cue (one phrase, or shorter than 1 s) has nothing to follow: left out, NaN if all are
    if len(listener_nods) != len(features):
        raise HeadposeError(None, f"{len(listener_nods)} listener nods for {len(features)} feature arrays")
    scores = []
    for nod, f in zip(listener_nods, features):
        nod, events = _signal(nod, "each listener nod"), prosodic_events(f, fps=fps)  # (T,), (T,)
        if len(nod) != len(events):
            raise HeadposeError(None, f"a listener nod of {len(nod)} frames for features of {len(events)} frames")
        if events.any():
            scores.append(coupling_score(np.diff(nod, prepend=nod[0]), events, fps, max_lag_s)[0])  # movement (T,)
    return float(np.mean(scores)) if scores else float("nan")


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
