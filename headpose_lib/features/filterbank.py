"""Audio features of section 3.3: 40 log mel filterbank values per motion frame, and their normalisation.

Timing. The motion runs at exactly 60000/1001 fps, so frame k is the instant t_k = k * 1001 / 60000 s, at
sample s_k = round(k * 16000 * 1001 / 60000) of the 16 kHz audio (`frame_instants`). An integer hop of 267
samples would drift by 0.067 samples a frame, about 0.9 frames a minute; placing every frame from its exact
time keeps audio frame k and motion frame k at the same instant at any length. The hop is 266 or 267 samples.

Window. Frame k's window is centred on its instant: the WIN_LENGTH = 534 = round(2 * 16000 * 1001 / 60000)
samples [s_k - 267, s_k + 267), i.e. [t_k - 1/59.94 s, t_k + 1/59.94 s) (`frame_starts`), with zeros beyond
either end of the audio. The symmetric Hamming window peaks half a sample (31 us) before s_k.

Spectrum. Each windowed frame is zero-padded to N_FFT = 1024 (the next power of two, 15.6 Hz bins; padding
interpolates, it adds no information), its power spectrum |X|^2 is weighted by 40 triangular HTK mel
filters from 0 to 8000 Hz without area normalisation, and the natural log is taken after flooring at
LOG_FLOOR = 1e-10 (for samples in [-1, 1], well below PCM16 quantisation noise, so only digital silence hits
it; silent audio gives log(1e-10) = -23.03 in every band). This equals librosa.feature.melspectrogram with
the same settings (tests/test_features.py); ours is numpy + scipy.fft in float32, in chunks of
512 frames, with a sparse filterbank product and no numba, single-threaded.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterable

import numpy as np
import scipy.fft
import scipy.sparse
from numpy.lib.stride_tricks import sliding_window_view

from headpose_lib.core.atomic import atomic_path
from headpose_lib.core.conventions import FPS_DEN, FPS_NUM, SAMPLE_RATE, n_frames_for, round_ratio
from headpose_lib.core.errors import HeadposeError
from headpose_lib.corpus.audio import resample

N_BANDS = 40
WIN_LENGTH = 534  # round(2 * 16000 * 1001 / 60000): "a sliding frame ... of 2/59.94 s"
HALF_WINDOW = WIN_LENGTH // 2  # 267 samples before the instant, 267 from it on
N_FFT = 1024
FMIN, FMAX = 0.0, SAMPLE_RATE / 2
LOG_FLOOR = 1e-10
CHUNK_FRAMES = 512  # frames per FFT batch: 2 MB of working memory, cache-friendly (faster than 4096)
NORM_FORMAT = "headpose-feature-norm"
STD_FLOOR = 1e-5  # a band that never changes (all silence) is centred, not divided by zero


def feature_settings() -> dict:
    """Everything that determines the features, for checking that cached features are still current."""
    return {"sample_rate": SAMPLE_RATE, "fps": [FPS_NUM, FPS_DEN], "n_bands": N_BANDS, "win_length": WIN_LENGTH,
            "window": "hamming-symmetric", "centred": True, "n_fft": N_FFT, "mel": "htk", "fmin": FMIN,
            "fmax": FMAX, "mel_norm": None, "power": 2.0, "log": "natural", "log_floor": LOG_FLOOR, "version": 1}


def frame_instants(n_frames: int, sr: int = SAMPLE_RATE) -> np.ndarray:
    """Sample s_k = round(k * sr * 1001 / 60000) at which motion frame k's instant falls, shape (n_frames,)."""
    k = np.arange(int(n_frames), dtype=np.int64)  # (n_frames,)
    return round_ratio(k * (sr * FPS_DEN), FPS_NUM)  # (n_frames,) int64, exact at any length


def frame_starts(n_frames: int) -> np.ndarray:
    """First sample of frame k's 534-sample window, s_k - 267 (negative at the start: zero padding), (n_frames,)."""
    return frame_instants(n_frames) - HALF_WINDOW  # (n_frames,) int64


@lru_cache(maxsize=None)
def hamming() -> np.ndarray:
    """Symmetric Hamming window, scipy.signal.get_window('hamming', 534, fftbins=False), shape (534,)."""
    import scipy.signal  # here, not above: its import costs each process that reads features over a second
    return scipy.signal.get_window("hamming", WIN_LENGTH, fftbins=False).astype(np.float32)  # (534,)


def _hz_to_mel(f: np.ndarray) -> np.ndarray:
    """HTK mel scale, 2595 log10(1 + f / 700)."""
    return 2595.0 * np.log10(1.0 + np.asarray(f, dtype=np.float64) / 700.0)


def _mel_to_hz(m: np.ndarray) -> np.ndarray:
    """Inverse of the HTK mel scale."""
    return 700.0 * (10.0 ** (np.asarray(m, dtype=np.float64) / 2595.0) - 1.0)


@lru_cache(maxsize=None)
def mel_filterbank() -> np.ndarray:
    """40 triangular HTK mel filters on the 513 rfft bins, no area norm (= librosa.filters.mel), (40, 513)."""
    fft_hz = np.fft.rfftfreq(N_FFT, d=1.0 / SAMPLE_RATE)  # (513,)
    edges = _mel_to_hz(np.linspace(_hz_to_mel(FMIN), _hz_to_mel(FMAX), N_BANDS + 2))  # (42,)
    width = np.diff(edges)  # (41,)
    ramps = edges[:, None] - fft_hz[None, :]  # (42, 513)
    rising = -ramps[:-2] / width[:-1, None]  # (40, 513)
    falling = ramps[2:] / width[1:, None]  # (40, 513)
    return np.maximum(0.0, np.minimum(rising, falling)).astype(np.float32)  # (40, 513)


@lru_cache(maxsize=None)
def _mel_weights_interleaved() -> scipy.sparse.csr_matrix:
    """The filterbank for interleaved (re, im) spectra, each bin's weight twice, as a sparse (1026, 40) matrix.

    Sparse (1976 non-zeros) rather than a dense BLAS product: it does 20x less work, and stays single-threaded,
    where multi-threaded OpenBLAS ran 20x slower whenever another process held one of the two cores.
    """
    return scipy.sparse.csr_matrix(np.repeat(mel_filterbank().T, 2, axis=0))  # (1026, 40)


def _as_float(samples: np.ndarray, source) -> np.ndarray:
    """Mono samples as float32, integer PCM scaled to [-1, 1) as soundfile does; checks shape and finiteness."""
    x = np.asarray(samples)
    if x.ndim != 1:
        raise HeadposeError(source, f"expected mono samples of shape (n,), got shape {x.shape}")
    if np.issubdtype(x.dtype, np.integer):
        x = x.astype(np.float32) / np.float32(-float(np.iinfo(x.dtype).min))
    elif not np.issubdtype(x.dtype, np.floating):
        raise HeadposeError(source, f"expected numeric samples, got dtype {x.dtype}")
    x = np.ascontiguousarray(x, dtype=np.float32)  # (n,)
    bad = ~np.isfinite(x)
    if bad.any():
        i = int(np.argmax(bad))
        raise HeadposeError(source, f"samples contain NaN or inf (first at sample {i})")
    return x


def _filterbank_at(x: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Log mel filterbank of the 534-sample windows x[starts[k]:starts[k] + 534], zeros outside x, (n, 40)."""
    n, window = len(x), hamming()  # (534,)
    fbank2 = _mel_weights_interleaved()  # (1026, 40) sparse
    out = np.empty((len(starts), N_BANDS), dtype=np.float32)  # (n_frames, 40)
    for a in range(0, len(starts), CHUNK_FRAMES):
        st = starts[a:a + CHUNK_FRAMES]  # (m,)
        lo, hi = int(st[0]), int(st[-1]) + WIN_LENGTH
        if lo < 0 or hi > n:  # "zero padding at the edges", only for the chunks that touch them
            seg = np.concatenate([np.zeros(max(-lo, 0), np.float32), x[max(lo, 0):min(hi, n)],
                                  np.zeros(max(hi - n, 0), np.float32)])  # (hi - lo,)
            st, lo = st - lo, 0
        else:
            seg = x
        frames = sliding_window_view(seg, WIN_LENGTH)[st]  # (m, 534) copied rows: every window, any hop
        frames *= window  # "each frame was multiplied by a Hamming window"
        spec = scipy.fft.rfft(frames, n=N_FFT, axis=1)  # (m, 513) complex64
        sq = spec.view(np.float32)  # (m, 1026) interleaved re, im
        sq *= sq  # re^2, im^2: summed into |X|^2 by the matrix product below
        mel = np.asarray(sq @ fbank2)  # (m, 40) "the filter bank values" of the power spectrum
        np.log(np.maximum(mel, LOG_FLOOR), out=out[a:a + len(st)])  # "the log of the filter bank values"
    return out


def log_filterbank(samples: np.ndarray, sr: int = SAMPLE_RATE, n_frames: int | None = None, *,
                   source: str | os.PathLike | None = None) -> np.ndarray:
    """40 log mel filterbank values for each motion frame of a whole channel, float32 (n_frames, 40).

    `n_frames` defaults to every frame the audio lasts (`n_frames_for`); pass a session's n_frames to get
    exactly its frames. `source` names the file in errors. Audio at another rate is resampled to 16 kHz.
    """
    x = _as_float(samples, source)  # (n,)
    if isinstance(sr, bool) or not isinstance(sr, (int, np.integer)) or sr <= 0:
        raise HeadposeError(source, f"sample rate must be a positive integer, got {sr!r}")
    if int(sr) != SAMPLE_RATE:
        x = resample(x, sr)  # (n * 16000 / sr,)
    if len(x) < WIN_LENGTH:
        raise HeadposeError(source, f"audio has {len(x)} samples at 16 kHz, shorter than one analysis window "
                                    f"of {WIN_LENGTH} samples (2/59.94 s)")
    available = n_frames_for(len(x))
    if n_frames is None:
        n_frames = available
    elif int(n_frames) < 1:
        raise HeadposeError(source, f"n_frames must be at least 1, got {n_frames}")
    elif int(n_frames) > available:
        raise HeadposeError(source, f"audio lasts {available} frames ({len(x)} samples at 16 kHz), "
                                    f"fewer than the {int(n_frames)} frames asked for")
    return _filterbank_at(x, frame_starts(int(n_frames)))  # (n_frames, 40)


def _check_features(f: np.ndarray, source) -> np.ndarray:
    """Features as float64 (n, 40), finite; HeadposeError otherwise."""
    f = np.asarray(f)
    if f.ndim != 2 or f.shape[1] != N_BANDS:
        raise HeadposeError(source, f"expected features of shape (n_frames, {N_BANDS}), got {f.shape}")
    if not np.isfinite(f).all():
        raise HeadposeError(source, "features contain NaN or inf")
    return f.astype(np.float64, copy=False)


@dataclass(frozen=True, eq=False)
class FeatureNorm:
    """Per-band mean and standard deviation: "We normalise all features to have unit variance and zero mean"."""

    mean: np.ndarray  # (40,) float64
    std: np.ndarray  # (40,) float64, at least STD_FLOOR
    n_frames: int  # frames it was fitted on

    @classmethod
    def fit(cls, features: Iterable[np.ndarray]) -> "FeatureNorm":
        """Fit on the training sessions' features only, one (n_frames, 40) array at a time (streaming)."""
        count, mean, m2 = 0, np.zeros(N_BANDS), np.zeros(N_BANDS)
        for f in features:
            f = _check_features(f, None)  # (n, 40)
            if len(f) == 0:
                continue
            n_b, mean_b = len(f), f.mean(axis=0)  # (40,)
            m2_b = np.square(f - mean_b).sum(axis=0)  # (40,)
            delta, total = mean_b - mean, count + n_b
            mean = mean + delta * (n_b / total)  # Chan et al. pairwise merge, stable for long corpora
            m2 = m2 + m2_b + np.square(delta) * (count * n_b / total)
            count = total
        if count == 0:
            raise HeadposeError(None, "cannot fit feature normalisation on zero frames")
        return cls(mean=mean, std=np.maximum(np.sqrt(m2 / count), STD_FLOOR), n_frames=count)

    def apply(self, features: np.ndarray) -> np.ndarray:
        """Normalised features (f - mean) / std, float32 of the same shape (..., 40)."""
        return ((np.asarray(features, dtype=np.float64) - self.mean) / self.std).astype(np.float32)

    def invert(self, normalised: np.ndarray) -> np.ndarray:
        """Log filterbank values back from normalised ones, float32 (..., 40)."""
        return (np.asarray(normalised, dtype=np.float64) * self.std + self.mean).astype(np.float32)

    def save(self, path: str | os.PathLike) -> None:
        """Write as JSON (with the feature settings it belongs to), atomically."""
        doc = {"format": NORM_FORMAT, "version": 1, "settings": feature_settings(), "n_frames": int(self.n_frames),
               "mean": [float(v) for v in self.mean], "std": [float(v) for v in self.std]}
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(doc, indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "FeatureNorm":
        """Read a saved normalisation; HeadposeError if missing, malformed or made with other feature settings."""
        try:
            doc = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise HeadposeError(path, "feature normalisation file does not exist") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise HeadposeError(path, f"cannot read feature normalisation ({type(e).__name__}: {e})") from None
        if not isinstance(doc, dict) or doc.get("format") != NORM_FORMAT:
            raise HeadposeError(path, f"not a {NORM_FORMAT} file")
        if doc.get("settings") != feature_settings():
            raise HeadposeError(path, "feature normalisation was fitted on features with other settings; refit it")
        try:
            mean, std = np.asarray(doc["mean"], np.float64), np.asarray(doc["std"], np.float64)  # (40,)
            n_frames = int(doc["n_frames"])
        except (KeyError, TypeError, ValueError) as e:
            raise HeadposeError(path, f"malformed feature normalisation ({e})") from None
        if mean.shape != (N_BANDS,) or std.shape != (N_BANDS,) or not (np.isfinite(mean).all() and (std > 0).all()):
            raise HeadposeError(path, f"feature normalisation needs {N_BANDS} finite means and positive stds")
        return cls(mean=mean, std=std, n_frames=n_frames)
