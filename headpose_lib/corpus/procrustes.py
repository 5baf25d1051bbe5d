"""Rigid head motion from 3D landmarks: Procrustes on the least deformed points, as in the paper.

"The 3D models were stabilised by selecting the least deformed points and, using Procrustes analysis,
rigid motion was separated from deformation." The points are chosen from the data alone (no anatomical
labels): after aligning every frame to the generalised Procrustes mean shape, the points whose positions
in the head frame vary least are the rigid ones. Each frame's rotation relative to a reference shape gives
the head rotation as Euler angles (`headpose_lib.core.rotation`). The mean shape and the point choice leave out
frames that fit far worse than the rest, so a corpus still holding failed reconstructions (the outliers
that preparation removes later) does not spoil them.

For a real corpus the reference is `frontal_reference`: the mean shape turned so that the mean rotation of
all frames is the identity, so "zero" rotation is the actor's average pose, not a true frontal face.
"""

from __future__ import annotations

import warnings

import numpy as np

from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.rotation import matrix_to_euler

CHUNK_FRAMES = 131072
MAX_FIT_FRAMES = 4000  # frames sampled (evenly) for the mean shape and the point selection
REJECT_FACTOR = 4.0  # a frame fitting the mean shape this many times worse than the median is left out
FAR_FROM_MEAN_DEG = 60.0  # frames turned further than this from the first mean pose do not count towards it


def kabsch(p: np.ndarray, q: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Best proper rotation R (..., 3, 3) and translation t (..., 3) with p ~ q @ R^T + t for p, q (..., N, 3).

    Weighted least squares (weights (N,) or (..., N), >= 0). A reflection is never returned: when the
    best orthogonal fit has det -1, the axis of least covariance is flipped. Batches with non-finite input
    give NaN.
    """
    p, q = np.broadcast_arrays(np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64))
    if p.shape[-1] != 3 or p.ndim < 2:
        raise HeadposeError(None, f"kabsch: points must be (..., N, 3), got {p.shape}")
    w = np.ones(p.shape[-2]) if weights is None else np.asarray(weights, dtype=np.float64)
    w = np.broadcast_to(w, p.shape[:-1])  # (..., N)
    w = w / w.sum(-1, keepdims=True)
    pc = np.einsum("...n,...ni->...i", w, p)  # (..., 3)
    qc = np.einsum("...n,...ni->...i", w, q)  # (..., 3)
    m = np.swapaxes((p - pc[..., None, :]) * w[..., None], -1, -2) @ (q - qc[..., None, :])  # (..., 3, 3)
    ok = np.isfinite(m).all(axis=(-2, -1)) & np.isfinite(pc).all(-1) & np.isfinite(qc).all(-1)  # (...)
    m = np.where(ok[..., None, None], m, 0.0)
    u, _, vt = np.linalg.svd(m)  # m = U S V^T, best rotation U diag(1, 1, d) V^T
    d = np.where(np.linalg.det(u @ vt) < 0.0, -1.0, 1.0)  # (...)
    u[..., :, 2] *= d[..., None]
    r = u @ vt  # (..., 3, 3)
    t = pc - np.einsum("...ij,...j->...i", r, qc)  # (..., 3)
    r = np.where(ok[..., None, None], r, np.nan)
    t = np.where(ok[..., None], t, np.nan)
    return r, t


def _check(landmarks: np.ndarray) -> np.ndarray:
    """Landmarks as an array (T, N, 3), or a HeadposeError naming the wrong shape."""
    x = np.asarray(landmarks)
    if x.ndim != 3 or x.shape[2] != 3:
        raise HeadposeError(None, f"landmarks must be (T, N, 3), got {x.shape}")
    return x


def _fit_frames(landmarks: np.ndarray, points: np.ndarray, max_frames: int) -> np.ndarray:
    """Up to max_frames evenly spaced frames (F, N, 3) float64 whose chosen points are all finite."""
    valid = np.flatnonzero(np.isfinite(landmarks[:, points]).all(axis=(1, 2)))
    if len(valid) == 0:
        raise HeadposeError(None, "no frame has all the chosen landmarks (every frame is lost)")
    if len(valid) > max_frames:
        valid = valid[np.linspace(0, len(valid) - 1, max_frames).round().astype(int)]
    return landmarks[valid].astype(np.float64)


def _align(frames: np.ndarray, points: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Every frame (F, N, 3) moved rigidly onto target (N, 3) by its chosen points."""
    r, t = kabsch(target[points], frames[:, points])  # target ~ frame @ R^T + t
    return frames @ np.swapaxes(r, -1, -2) + t[:, None, :]  # (F, N, 3)


def _nanmean0(x: np.ndarray) -> np.ndarray:
    """Mean over axis 0 ignoring NaN, without the empty-slice warning (all-NaN gives NaN)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=0)


def _frame_rms(aligned: np.ndarray, points: np.ndarray, target: np.ndarray) -> np.ndarray:
    """RMS distance (F,) of each aligned frame's chosen points from the target's."""
    return np.sqrt(((aligned[:, points] - target[points]) ** 2).sum(-1).mean(-1))


def _initial_shape(frames: np.ndarray, points: np.ndarray, n_candidates: int = 8, n_judges: int = 400) -> np.ndarray:
    """The candidate frame (N, 3) that the other frames fit best (least median residual): not a failed one."""
    picks = np.linspace(0, len(frames) - 1, min(n_candidates, len(frames))).round().astype(int)
    judges = frames[np.linspace(0, len(frames) - 1, min(n_judges, len(frames))).round().astype(int)]
    scores = [np.median(_frame_rms(_align(judges, points, frames[i]), points, frames[i])) for i in picks]
    start = frames[picks[int(np.argmin(scores))]]
    return start - start[points].mean(0)


def _mean_shape(frames: np.ndarray, points: np.ndarray, iters: int, tol: float,
                start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Generalised Procrustes mean (N, 3), centred on the points' centroid, and the frames it kept (F,) bool.

    Frames that fit the mean far worse than the typical frame (REJECT_FACTOR times the median RMS residual
    on the chosen points: failed reconstructions, not blinks or speech) are left out of the average.
    The iteration starts from `start` (N, 3) when given, else from a frame chosen by `_initial_shape`.
    """
    mean = _initial_shape(frames, points) if start is None else start - start[points].mean(0)  # (N, 3)
    keep = np.ones(len(frames), dtype=bool)
    for _ in range(iters):
        aligned = _align(frames, points, mean)  # (F, N, 3)
        rms = _frame_rms(aligned, points, mean)  # (F,)
        keep = rms <= REJECT_FACTOR * np.median(rms)
        new = _nanmean0(aligned[keep])  # (N, 3)
        new = new - new[points].mean(0)
        change = np.sqrt(np.mean((new[points] - mean[points]) ** 2))
        mean = new
        if change < tol:
            break
    return mean, keep


def _points(points: np.ndarray | None, n: int) -> np.ndarray:
    """Point indices as an int array; all n points when None."""
    idx = np.arange(n) if points is None else np.asarray(points, dtype=np.int64).reshape(-1)
    if len(idx) < 3:
        raise HeadposeError(None, f"Procrustes needs at least 3 points, got {len(idx)}")
    return idx


def generalised_mean_shape(landmarks: np.ndarray, points: np.ndarray | None = None, iters: int = 20,
                           max_frames: int = MAX_FIT_FRAMES, tol: float = 1e-6) -> np.ndarray:
    """Generalised Procrustes (rigid, no scale) mean shape (N, 3) of landmarks (T, N, 3), aligned on `points`.

    Frames with NaN in the chosen points are skipped; at most `max_frames` evenly spaced frames are used;
    frames that fit far worse than the rest (failed reconstructions) are left out of the average. The result
    is centred on the centroid of `points`, in the orientation of the sampled frame the others fit best.
    """
    x = _check(landmarks)
    pts = _points(points, x.shape[1])
    return _mean_shape(_fit_frames(x, pts, max_frames), pts, iters, tol)[0]


def least_deformed_points(landmarks: np.ndarray, n_points: int = 16, iters: int = 3,
                          max_frames: int = MAX_FIT_FRAMES) -> np.ndarray:
    """Indices (n_points,) of the points that deform least, chosen from the data, sorted ascending.

    Start from all points; each round aligns the frames to their mean shape on the current points, ranks
    every point by its mean squared residual (its variance in the head frame, corrected for the pull a
    point has on a fit it belongs to, `_leverage`) and keeps the steadiest, shrinking the set
    geometrically to n_points so that deforming points stop biasing the alignment.
    """
    x = _check(landmarks)
    n = x.shape[1]
    if not 3 <= n_points <= n:
        raise HeadposeError(None, f"n_points must lie in [3, {n}], got {n_points}")
    pts = np.arange(n)
    frames = _fit_frames(x, pts, max_frames)  # (F, N, 3)
    sizes = np.geomspace(n, n_points, iters + 1)[1:].round().astype(int)
    sizes[-1] = n_points
    mean = None
    for size in sizes:
        mean, keep = _mean_shape(frames, pts, iters=10, tol=1e-4, start=mean)
        resid = ((_align(frames[keep], pts, mean) - mean) ** 2).sum(-1).mean(0)  # (N,)
        h = _leverage(mean, pts)  # (N,)
        inside = np.isin(np.arange(n), pts)
        own = resid * 3.0 / np.where(inside, 3.0 - h, 3.0 + h)  # each point's own variance, fit bias removed
        pts = np.sort(np.argsort(own, kind="stable")[:size])
    return pts


def _leverage(shape: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Leverage tr(H_ii) (N,) of every point of shape (N, 3) in a small-motion rigid fit on `points`.

    A point inside the fitting set pulls the fit towards itself, so its squared residual has expectation
    s^2 (3 - h) rather than 3 s^2, while a point outside it has s^2 (3 + h), as in leave-one-out regression.
    For the linearised fit x_i + t + w x x_i, h = 3/K + |x_i|^2 tr(J^-1) - x_i^T J^-1 x_i with x_i relative
    to the set's centroid and J = sum over the set of (|x|^2 I - x x^T), its inertia tensor.
    """
    x = shape - shape[points].mean(0)  # (N, 3)
    xs = x[points]  # (K, 3)
    j = (xs ** 2).sum() * np.eye(3) - xs.T @ xs  # (3, 3)
    j_inv = np.linalg.inv(j)
    sq = (x ** 2).sum(-1)  # (N,)
    return 3.0 / len(points) + sq * np.trace(j_inv) - np.einsum("ni,ij,nj->n", x, j_inv, x)


def recover_rigid(landmarks: np.ndarray, points: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame rigid motion R (T, 3, 3), t (T, 3) with frame ~ reference @ R^T + t on `points`; NaN if lost."""
    x = _check(landmarks)
    pts = _points(points, x.shape[1])
    ref = np.asarray(reference, dtype=np.float64)[pts]  # (K, 3)
    r = np.empty((len(x), 3, 3))
    t = np.empty((len(x), 3))
    for a in range(0, len(x), CHUNK_FRAMES):
        r[a:a + CHUNK_FRAMES], t[a:a + CHUNK_FRAMES] = kabsch(x[a:a + CHUNK_FRAMES, pts].astype(np.float64), ref)
    return r, t


def recover_rotation(landmarks: np.ndarray, points: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Head rotation (T, 3) in degrees (nod x, yaw y, roll z) of each frame relative to `reference` (N, 3)."""
    return matrix_to_euler(recover_rigid(landmarks, points, reference)[0])  # NaN rows stay NaN


def stabilise(landmarks: np.ndarray, points: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The deformation left when rigid motion is removed: every frame (T, N, 3) moved onto the reference."""
    x = _check(landmarks)
    r, t = recover_rigid(x, points, reference)
    return np.einsum("tji,tnj->tni", r, x - t[:, None, :])  # R^T (x - t), (T, N, 3)


def chordal_mean(rotations: np.ndarray) -> np.ndarray:
    """Chordal L2 mean (3, 3) of rotations (T, 3, 3): their sum projected onto SO(3); NaN rows ignored."""
    r = np.asarray(rotations, dtype=np.float64)
    ok = np.isfinite(r).all(axis=(1, 2))
    if not ok.any():
        raise HeadposeError(None, "chordal_mean: no finite rotation")
    u, _, vt = np.linalg.svd(r[ok].sum(0))
    u[:, 2] *= np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ vt


def frontal_reference(landmarks: np.ndarray, points: np.ndarray, max_frames: int = MAX_FIT_FRAMES) -> np.ndarray:
    """The GPA mean shape (N, 3) turned so that the chordal mean rotation of all frames relative to it is I.

    Landmarks carry no notion of "frontal": on a real corpus zero rotation then means the actor's average
    pose over the whole recording, and angles are deviations from it. Every usable frame counts, except
    frames turned more than FAR_FROM_MEAN_DEG from a first estimate (flipped reconstructions).
    """
    x = _check(landmarks)
    pts = _points(points, x.shape[1])
    mean = generalised_mean_shape(x, pts, max_frames=max_frames)  # (N, 3)
    r = recover_rigid(x, pts, mean)[0]  # (T, 3, 3): frames ~ R_t mean
    first = chordal_mean(r)
    cos_far = np.cos(np.deg2rad(FAR_FROM_MEAN_DEG))
    near = np.einsum("tij,ij->t", r, first) >= 1.0 + 2.0 * cos_far  # trace(R_t first^T) = 1 + 2 cos(angle)
    r_bar = chordal_mean(r[near]) if near.any() else first  # R_t = R'_t r_bar
    ref = mean @ r_bar.T  # frames ~ (R_t r_bar^T) ref, whose chordal mean is I
    return ref - ref[pts].mean(0)
