"""Reading one actor's audio channel as 16 kHz mono float32, and writing deterministic PCM16 WAV files.

Reading (`load_audio`) goes through soundfile, so WAV and FLAC (and anything else libsndfile reads) work,
with integer PCM of any width scaled to [-1, 1) and float files taken as stored. Several channels are mixed
to mono by their mean unless `channel` picks one (0 is the first). Any other sample rate is resampled to
16 kHz by `resample` below (scipy.signal.resample_poly, a Kaiser-windowed polyphase filter). A missing,
unreadable or empty file, NaN or inf samples, and audio shorter than one analysis window (2/59.94 s) are
HeadposeErrors naming the file. Silence is not an error: its features are the log floor, log(1e-10).
"""

from __future__ import annotations

import os
import re
import wave
from math import gcd
from pathlib import Path

import numpy as np
import soundfile as sf

from headpose_lib.core.atomic import atomic_path
from headpose_lib.core.conventions import SAMPLE_RATE, window_samples
from headpose_lib.core.errors import HeadposeError

PCM16_SCALE = 32768  # soundfile reads PCM16 value v as v / 32768; we write round(x * 32768), clipped


def resample(samples: np.ndarray, sr: int, target_sr: int = SAMPLE_RATE) -> np.ndarray:
    """Polyphase resampling (scipy.signal.resample_poly, Kaiser beta 5 filter) to target_sr, float32 (n_out,)."""
    sr, target_sr = int(sr), int(target_sr)
    if sr == target_sr:
        return np.asarray(samples, dtype=np.float32)
    g = gcd(sr, target_sr)
    import scipy.signal  # here, not above: a process that only reads features never pays for importing it
    out = scipy.signal.resample_poly(np.asarray(samples, dtype=np.float32), target_sr // g, sr // g)
    return out.astype(np.float32, copy=False)  # (ceil(n * target_sr / sr),)


def _read(path: Path) -> tuple[np.ndarray, int]:
    """All channels of an audio file as float32 (n, channels), and its sample rate."""
    if not path.exists():
        raise HeadposeError(path, "audio file does not exist")
    if not path.is_file():
        raise HeadposeError(path, "audio path is not a file")
    try:
        data, sr = sf.read(path, dtype="float32", always_2d=True)  # (n, channels)
    except (sf.SoundFileError, RuntimeError, EOFError, ValueError) as e:
        detail = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        detail = re.sub(r"^Error opening .*?: ", "", detail)  # soundfile repeats the path; we name it once
        if "does not exist" in detail:  # libsndfile says so of an existing file it cannot decode (e.g. a bad MP3)
            detail = "not a format libsndfile can decode"
        raise HeadposeError(path, f"cannot read audio: {detail}") from None
    return data, int(sr)


def _select(data: np.ndarray, channel: int | str, path: Path) -> np.ndarray:
    """One mono channel from (n, channels): their mean for channel='mean', else the channel of that index."""
    n_ch = data.shape[1]
    if isinstance(channel, str):
        if channel != "mean":
            raise HeadposeError(path, f"channel must be 'mean' or a channel index, got {channel!r}")
        return data[:, 0] if n_ch == 1 else data.mean(axis=1, dtype=np.float64).astype(np.float32)  # (n,)
    if isinstance(channel, bool) or not isinstance(channel, (int, np.integer)) or not 0 <= channel < n_ch:
        raise HeadposeError(path, f"channel {channel!r} does not exist: the file has {n_ch} channel(s), 0..{n_ch - 1}")
    return np.ascontiguousarray(data[:, int(channel)])  # (n,)


def load_audio(path: str | os.PathLike, channel: int | str = "mean", target_sr: int = SAMPLE_RATE) -> np.ndarray:
    """One channel of an audio file as float32 mono samples at target_sr, shape (n_samples,)."""
    path = Path(path)
    data, sr = _read(path)  # (n, channels)
    if data.shape[0] == 0:
        raise HeadposeError(path, "audio file contains no samples")
    bad = ~np.isfinite(data)
    if bad.any():
        i = int(np.argmax(bad.any(axis=1)))
        raise HeadposeError(path, f"audio contains NaN or inf samples (first at {i / sr:.3f} s, sample {i})")
    x = _select(data, channel, path)  # (n,)
    del data
    x = resample(x, sr, target_sr)  # (n * target_sr / sr,)
    need = window_samples(target_sr)
    if len(x) < need:
        raise HeadposeError(path, f"audio lasts {len(x) / target_sr * 1000:.1f} ms ({len(x)} samples at "
                                  f"{target_sr} Hz), shorter than one analysis window of {need} samples (2/59.94 s)")
    return x


def to_pcm16(samples: np.ndarray) -> np.ndarray:
    """Float samples in [-1, 1] as int16 round(x * 32768), clipped to [-32768, 32767]; int16 passes through."""
    x = np.asarray(samples)
    if x.dtype == np.int16:
        return x
    if not np.issubdtype(x.dtype, np.floating):
        raise TypeError(f"expected float or int16 samples, got dtype {x.dtype}")
    return np.clip(np.rint(x.astype(np.float64) * PCM16_SCALE), -32768, 32767).astype(np.int16)  # (n,)


def write_wav(path: str | os.PathLike, samples: np.ndarray, sr: int = SAMPLE_RATE) -> Path:
    """Write mono samples as a PCM16 WAV, atomically; the same samples always give the same bytes."""
    path = Path(path)
    x = np.asarray(samples)
    if x.ndim != 1:
        raise HeadposeError(path, f"expected mono samples of shape (n,), got shape {x.shape}")
    if isinstance(sr, bool) or not isinstance(sr, (int, np.integer)) or sr <= 0:
        raise HeadposeError(path, f"sample rate must be a positive integer, got {sr!r}")
    if np.issubdtype(x.dtype, np.floating) and not np.isfinite(x).all():
        raise HeadposeError(path, "samples contain NaN or inf")
    try:
        pcm = to_pcm16(x)  # (n,) int16
    except TypeError as e:
        raise HeadposeError(path, str(e)) from None
    with atomic_path(path) as tmp:
        with wave.open(str(tmp), "wb") as w:  # the wave module writes a fixed 44-byte header, no metadata
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(int(sr))
            w.writeframes(pcm.astype("<i2", copy=False).tobytes())
    return path
