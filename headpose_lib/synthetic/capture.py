"""Simulated stereo AAM capture: the posed, deforming face in the camera frame, with tracking noise and failures.

A frame is  X = R(angles + jitter) @ (template + deformation) + pivot + drift + translation jitter + noise:
the face of `headpose_lib.synthetic.face` posed by the true head rotation, moved by a slow drift of the head's
position, then corrupted the way a stereo AAM reconstruction is. The rigid jitter is a per-frame error in
the pose of the whole tracked shape, added to the Euler angles, so Procrustes recovers angles + jitter and
the jitter reaches the recovered rotation (and its deltas) directly. With AR(1) coefficient rho and
per-axis std s, the jitter adds variance 2 s^2 (1 - rho) to delta 1 and s^2 (6 - 8 rho + 2 rho^2) to delta 2.

Random draws, in order, all from the caller's generator: drift, rigid jitter, translation jitter, then the
landmark noise chunk by chunk; the same generator state gives identical bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from headpose_lib.core.conventions import FPS
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.rotation import euler_to_matrix
from headpose_lib.synthetic import face

PIVOT_IN_CAMERA_MM = np.array([0.0, -60.0, -850.0])  # the head pivot sits 85 cm in front of the camera
CHUNK_FRAMES = 65536


@dataclass(frozen=True)
class CaptureNoise:
    """Tracking error of the stereo AAM reconstruction (all std, per frame)."""

    landmark_std_mm: float = 0.2          # independent Gaussian error per landmark and axis (X, Y)
    depth_factor: float = 1.5             # the Z (depth) error is this many times larger, as in stereo
    jitter_deg: tuple[float, float, float] = (0.1, 0.1, 0.1)  # rigid pose error of the whole shape, per axis
    jitter_corr: float = 0.0              # AR(1) coefficient of the rigid jitter per frame (0 = white)
    translation_std_mm: float = 0.2       # rigid position error of the whole shape, per axis


NO_NOISE = CaptureNoise(0.0, 1.0, (0.0, 0.0, 0.0), 0.0, 0.0)


def _ar1(white: np.ndarray, rho: float) -> np.ndarray:
    """Stationary AR(1) y_t = rho y_(t-1) + sqrt(1 - rho^2) w_t, y_0 = w_0, along axis 0 of `white` (T, ...)."""
    if not -1.0 < rho < 1.0:
        raise HeadposeError(None, f"jitter_corr must lie in (-1, 1), got {rho}")
    if len(white) < 2:
        return white
    y = lfilter([np.sqrt(1.0 - rho * rho)], [1.0, -rho], white[1:], axis=0, zi=rho * white[:1])[0]  # (T-1, ...)
    return np.concatenate([white[:1], y], axis=0)


def rigid_jitter(n_frames: int, noise: CaptureNoise, rng: np.random.Generator) -> np.ndarray:
    """Per-frame rigid pose error (T, 3) in degrees: Gaussian with std `noise.jitter_deg`, AR(1) in time."""
    white = rng.standard_normal((n_frames, 3)) * np.asarray(noise.jitter_deg, dtype=np.float64)  # (T, 3)
    return _ar1(white, float(noise.jitter_corr)) if noise.jitter_corr else white


def head_drift(n_frames: int, rng: np.random.Generator, drift_mm: float = 3.0) -> np.ndarray:
    """Slow drift of the head pivot (T, 3) in mm: an offset plus three slow sinusoids per axis, RMS ~drift_mm."""
    offset = rng.uniform(-1.0, 1.0, 3) * drift_mm  # (3,)
    freq = np.exp(rng.uniform(np.log(0.005), np.log(0.1), (3, 3)))  # (axis, component) Hz
    phase = rng.uniform(0.0, 2.0 * np.pi, (3, 3))
    amp = rng.normal(0.0, drift_mm / np.sqrt(1.5), (3, 3))  # three sinusoids of RMS |amp|/sqrt(2) each
    t = np.arange(n_frames) / FPS  # (T,)
    waves = np.sin(2.0 * np.pi * freq[None] * t[:, None, None] + phase[None])  # (T, 3, 3)
    return offset + (amp[None] * waves).sum(-1)  # (T, 3)


def capture_landmarks(angles_deg: np.ndarray, jaw: np.ndarray, brow: np.ndarray, blink: np.ndarray,
                      actor: str, rng: np.random.Generator, noise: CaptureNoise = CaptureNoise(),
                      drift_mm: float = 3.0) -> np.ndarray:
    """Landmarks (T, 62, 3) float32 in mm, camera frame, for true angles (T, 3) and deformations (T,)."""
    angles = np.asarray(angles_deg, dtype=np.float64)
    if angles.ndim != 2 or angles.shape[1] != 3:
        raise HeadposeError(None, f"capture: angles must be (T, 3), got {angles.shape}")
    n = len(angles)
    jaw, brow, blink = (np.asarray(v, dtype=np.float64) for v in (jaw, brow, blink))
    for name, v in (("jaw", jaw), ("brow", brow), ("blink", blink)):
        if v.shape != (n,):
            raise HeadposeError(None, f"capture: {name} must be ({n},), got {v.shape}")
    shape = face.template(actor)  # (62, 3)
    position = PIVOT_IN_CAMERA_MM + head_drift(n, rng, drift_mm)  # (T, 3)
    posed = angles + rigid_jitter(n, noise, rng)  # (T, 3)
    position = position + rng.standard_normal((n, 3)) * noise.translation_std_mm  # (T, 3)
    axis_std = noise.landmark_std_mm * np.array([1.0, 1.0, noise.depth_factor], dtype=np.float32)  # (3,)

    out = np.empty((n, face.N_LANDMARKS, 3), dtype=np.float32)  # (T, 62, 3)
    for a in range(0, n, CHUNK_FRAMES):
        b = min(a + CHUNK_FRAMES, n)
        pts = (shape + face.deform(jaw[a:b], brow[a:b], blink[a:b], actor)).astype(np.float32)  # (C, 62, 3)
        r = euler_to_matrix(posed[a:b]).astype(np.float32)  # (C, 3, 3)
        np.matmul(pts, np.swapaxes(r, 1, 2), out=out[a:b])  # row vectors: X = P R^T
        out[a:b] += position[a:b, None, :].astype(np.float32)
        if noise.landmark_std_mm > 0.0:
            out[a:b] += rng.standard_normal((b - a, face.N_LANDMARKS, 3), dtype=np.float32) * axis_std
    return out


FAILURE_KINDS = {"spike": ("noise", "jump"), "flip": ("mirror", "rotate"), "dropout": ("nan", "collapse")}


def _axis_angle(axis: np.ndarray, deg: float) -> np.ndarray:
    """Rotation matrix (3, 3) of `deg` degrees about the unit vector `axis` (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    a = np.deg2rad(deg)
    return np.eye(3) + np.sin(a) * kx + (1.0 - np.cos(a)) * (kx @ kx)


def _rotate_about_centroid(x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotate each frame of x (F, 62, 3) by r (3, 3) about that frame's centroid."""
    c = x.mean(axis=1, keepdims=True)  # (F, 1, 3)
    return (x - c) @ r.T + c


def _stretch(n: int, rng: np.random.Generator, lo: float, hi: float) -> tuple[int, int]:
    """A random run of frames [a, b) covering between lo and hi of n frames (at least 2 frames)."""
    length = min(n, max(2, int(round(rng.uniform(lo, hi) * n))))
    a = int(rng.integers(0, n - length + 1))
    return a, a + length


def inject_failure(landmarks: np.ndarray, kind: str, rng: np.random.Generator,
                   variant: str | None = None) -> tuple[np.ndarray, str]:
    """Break one utterance's landmarks (T, 62, 3) as a failed reconstruction; returns a copy and a description.

    "spike": 1-3 frames with landmark errors of 40-80 mm ("noise") or the shape turned 30-90 degrees and
    shifted ("jump"). "flip": 25-60% of the frames mirrored left to right ("mirror") or turned 150-180
    degrees about X, Y or Z ("rotate"), as stereo mismatches produce. (A mirror in depth is not used: on a
    face this shallow it fits a rotation with the yaw negated, which reads as plausible motion.)
    "dropout": 20-60% of the frames lost, as NaN ("nan", seen as NaN in the recovered rotation) or
    collapsed onto the camera origin with 0.5 mm noise ("collapse", seen as random rotations).
    `variant` picks one, else the generator does. The input is never modified.
    """
    if kind not in FAILURE_KINDS:
        raise HeadposeError(None, f"unknown failure kind {kind!r}: expected one of {sorted(FAILURE_KINDS)}")
    x = np.asarray(landmarks)
    if x.ndim != 3 or x.shape[1:] != (face.N_LANDMARKS, 3) or len(x) < 2:
        raise HeadposeError(None, f"inject_failure: landmarks must be (T >= 2, 62, 3), got {x.shape}")
    choice = FAILURE_KINDS[kind]
    v = choice[int(rng.integers(len(choice)))] if variant is None else variant
    if v not in choice:
        raise HeadposeError(None, f"failure {kind!r} has variants {list(choice)}, not {v!r}")
    n = len(x)
    work = x.astype(np.float64)  # (T, 62, 3), a copy

    if kind == "spike":
        frames = np.sort(rng.choice(n, size=min(n, int(rng.integers(1, 4))), replace=False))
        if v == "noise":
            std = rng.uniform(40.0, 80.0)
            work[frames] += rng.standard_normal((len(frames), face.N_LANDMARKS, 3)) * std
            what = f"landmark errors of {std:.0f} mm"
        else:
            deg = rng.uniform(30.0, 90.0) * rng.choice([-1.0, 1.0])
            shift = rng.normal(0.0, 20.0, 3)  # (3,)
            work[frames] = _rotate_about_centroid(work[frames], _axis_angle(rng.normal(size=3), deg)) + shift
            what = f"shape turned {abs(deg):.0f} degrees"
        desc = f"spike/{v}: frames {frames.tolist()} {what}"
    elif kind == "flip":
        a, b = _stretch(n, rng, 0.25, 0.6)
        if v == "mirror":  # left and right swapped: no rotation fits, the best reads as ~180 degrees of yaw
            c = work[a:b].mean(axis=1, keepdims=True)  # (F, 1, 3)
            work[a:b, :, 0] = 2.0 * c[..., 0] - work[a:b, :, 0]
            what = "mirrored left to right"
        else:
            axis = int(rng.integers(3))
            deg = rng.uniform(150.0, 180.0)
            work[a:b] = _rotate_about_centroid(work[a:b], _axis_angle(np.eye(3)[axis], deg))
            what = f"turned {deg:.0f} degrees about {'XYZ'[axis]}"
        desc = f"flip/{v}: frames {a}:{b} {what}"
    else:
        a, b = _stretch(n, rng, 0.2, 0.6)
        if v == "nan":
            work[a:b] = np.nan
            what = "lost (NaN)"
        else:
            work[a:b] = rng.standard_normal((b - a, face.N_LANDMARKS, 3)) * 0.5
            what = "collapsed to the camera origin"
        desc = f"dropout/{v}: frames {a}:{b} {what}"
    return work.astype(x.dtype), desc
