"""Procrustes: exact Kabsch, least deformed points from data, and head rotation recovered from capture."""

import numpy as np
import pytest

from headpose_lib.core.conventions import FPS
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.rotation import euler_to_matrix, matrix_to_euler
from headpose_lib.corpus import procrustes
from headpose_lib.synthetic import capture, face

RECOVERY_RMS_DEG = 0.25  # recovered minus true angles, default CaptureNoise with the jitter switched off


def _motion(n, rng):
    """Smooth head motion (n, 3) degrees and speech-like jaw, brow, blink (n,) for tests."""
    t = np.arange(n) / FPS
    f = rng.uniform(0.2, 0.7, 3)
    angles = np.array([5.0, 10.0, 4.0]) * np.sin(2 * np.pi * f * t[:, None] + rng.uniform(0, 6, 3))
    jaw = np.clip(0.3 + 0.3 * np.sin(2 * np.pi * 4.0 * t) + 0.1 * rng.standard_normal(n), 0.0, 1.0)
    brow = np.clip(np.sin(2 * np.pi * 0.3 * t), 0.0, 1.0)
    blink = (np.sin(2 * np.pi * 0.35 * t) > 0.95).astype(float)
    return angles, jaw, brow, blink


def _random_rotations(n, rng):
    q = rng.standard_normal((n, 4))
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]).transpose(2, 0, 1)


def _angle_deg(r):
    """Rotation angle in degrees of rotation matrices (..., 3, 3)."""
    return np.degrees(np.arccos(np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)))


def test_euler_round_trip():
    rng = np.random.default_rng(1)
    a = rng.uniform([-80, -179, -179], [80, 179, 179], (1000, 3))
    assert np.abs(matrix_to_euler(euler_to_matrix(a)) - a).max() < 1e-9


def test_kabsch_exact_batched():
    rng = np.random.default_rng(2)
    r_true = _random_rotations(64, rng)
    q = rng.normal(0, 50, (64, 20, 3))
    t_true = rng.normal(0, 100, (64, 3))
    for t in (np.zeros_like(t_true), t_true):
        p = q @ np.swapaxes(r_true, 1, 2) + t[:, None]
        r, t_hat = procrustes.kabsch(p, q)
        assert np.abs(r - r_true).max() < 1e-9 and np.abs(t_hat - t).max() < 1e-9
        assert np.abs(np.linalg.det(r) - 1).max() < 1e-12


def test_kabsch_weights_ignore_bad_points():
    rng = np.random.default_rng(3)
    r_true = _random_rotations(1, rng)[0]
    q = rng.normal(0, 50, (30, 3))
    p = q @ r_true.T + 7.0
    p[:5] += rng.normal(0, 30, (5, 3))  # corrupted points, weight 0
    w = np.r_[np.zeros(5), np.ones(25)]
    r, t = procrustes.kabsch(p, q, weights=w)
    assert np.abs(r - r_true).max() < 1e-9 and np.abs(t - 7.0).max() < 1e-9


def test_kabsch_never_reflects():
    rng = np.random.default_rng(4)
    q = rng.normal(0, 50, (40, 3)) * [3.0, 2.0, 0.5]  # flattest along Z
    p = q * [1.0, 1.0, -1.0]  # a mirror image: no proper rotation fits exactly
    r, _ = procrustes.kabsch(p, q)
    assert abs(np.linalg.det(r) - 1.0) < 1e-12 and np.abs(r @ r.T - np.eye(3)).max() < 1e-12
    best = np.sum((p - q @ r.T) ** 2)
    for other in _random_rotations(500, rng):  # no proper rotation beats it
        assert np.sum((p - q @ other.T) ** 2) >= best - 1e-6


def test_kabsch_nan_batch_is_nan():
    q = np.random.default_rng(5).normal(0, 50, (3, 10, 3))
    p = q.copy()
    p[1, 4] = np.nan
    r, t = procrustes.kabsch(p, q)
    assert np.isnan(r[1]).all() and np.isnan(t[1]).all()
    assert np.abs(r[[0, 2]] - np.eye(3)).max() < 1e-12


def test_mean_shape_recovers_template():
    rng = np.random.default_rng(6)
    angles = rng.normal(0, 10, (200, 3))
    x = capture.capture_landmarks(angles, *np.zeros((3, 200)), "A", rng, capture.NO_NOISE).astype(np.float64)
    x[17] = np.nan
    mean = procrustes.generalised_mean_shape(x)
    r, t = procrustes.kabsch(face.template("A"), mean)
    assert np.abs(mean @ r.T + t - face.template("A")).max() < 1e-3  # float32 landmarks


def test_least_deformed_points_are_rigid():
    rng = np.random.default_rng(7)
    angles, jaw, brow, blink = _motion(3000, rng)
    x = capture.capture_landmarks(angles, jaw, brow, blink, "B", rng)
    pts = procrustes.least_deformed_points(x, n_points=16)
    assert len(pts) == 16 and np.array_equal(pts, np.unique(pts))
    assert np.isin(pts, face.RIGID).mean() >= 0.8
    moving = np.concatenate([face.GROUPS[g] for g in ("jaw", "chin", "outer_lips", "inner_lips", "brows")])
    assert not np.isin(pts, moving).any()


def test_point_choice_and_reference_survive_failed_reconstructions():
    rng = np.random.default_rng(12)
    angles, jaw, brow, blink = _motion(3000, rng)
    x = capture.capture_landmarks(angles, jaw, brow, blink, "A", rng)
    for start, kind, variant in ((300, "flip", "mirror"), (1200, "dropout", "collapse"),
                                 (2000, "spike", "noise"), (2500, "flip", "rotate")):
        x[start:start + 100] = capture.inject_failure(x[start:start + 100], kind, rng, variant)[0]
    pts = procrustes.least_deformed_points(x)
    assert np.isin(pts, face.RIGID).mean() >= 0.8
    ref = procrustes.frontal_reference(x, pts)
    offset = procrustes.chordal_mean(np.swapaxes(procrustes.recover_rigid(x, pts, ref)[0][:300], 1, 2)
                                     @ euler_to_matrix(angles[:300]))
    assert _angle_deg(offset @ procrustes.chordal_mean(euler_to_matrix(angles)).T) < 0.3


def test_recover_rotation_matches_truth():
    rng = np.random.default_rng(8)
    angles, jaw, brow, blink = _motion(4000, rng)
    quiet = capture.CaptureNoise(jitter_deg=(0.0, 0.0, 0.0))
    x = capture.capture_landmarks(angles, jaw, brow, blink, "A", rng, quiet)
    x[100:110] = np.nan
    pts = procrustes.least_deformed_points(x)
    rec = procrustes.recover_rotation(x, pts, face.template("A"))
    assert rec.shape == (4000, 3) and np.isnan(rec[100:110]).all()
    err = np.delete(rec - angles, range(100, 110), 0)
    assert np.isfinite(err).all()
    assert np.sqrt(np.mean(err ** 2)) < RECOVERY_RMS_DEG
    assert np.abs(err.mean(0)).max() < 0.05  # no bias from the deforming face


def test_rigid_jitter_reaches_angles_directly():
    rng = np.random.default_rng(9)
    angles, jaw, brow, blink = _motion(4000, rng)
    noise = capture.CaptureNoise(landmark_std_mm=0.0, jitter_deg=(0.2, 0.4, 0.1), translation_std_mm=0.0)
    x = capture.capture_landmarks(angles, jaw, brow, blink, "B", rng, noise)
    rec = procrustes.recover_rotation(x, face.RIGID, face.template("B"))
    std = (rec - angles).std(0)
    assert np.allclose(std, [0.2, 0.4, 0.1], rtol=0.06)
    d2 = np.diff(rec - angles, 2, axis=0).std(0)
    assert np.allclose(d2, np.sqrt(6) * np.array([0.2, 0.4, 0.1]), rtol=0.08)


def test_frontal_reference_centres_the_pose():
    rng = np.random.default_rng(10)
    angles, jaw, brow, blink = _motion(3000, rng)
    angles = angles + [8.0, -12.0, 3.0]  # the actor's average pose is not frontal
    x = capture.capture_landmarks(angles, jaw, brow, blink, "A", rng)
    pts = procrustes.least_deformed_points(x)
    ref = procrustes.frontal_reference(x, pts)
    r_rec = procrustes.recover_rigid(x, pts, ref)[0]
    assert np.abs(procrustes.chordal_mean(r_rec) - np.eye(3)).max() < 1e-9
    offset = np.swapaxes(r_rec, 1, 2) @ euler_to_matrix(angles)  # R_rec^T R_true: the reference's pose, constant
    g = procrustes.chordal_mean(offset)
    assert np.sqrt(np.mean(_angle_deg(offset @ g.T) ** 2)) < 0.6
    truth_mean = procrustes.chordal_mean(euler_to_matrix(angles))  # the reference faces the average pose
    assert _angle_deg(g @ truth_mean.T) < 0.2


def test_stabilise_removes_rigid_motion():
    rng = np.random.default_rng(11)
    angles, jaw, brow, blink = _motion(500, rng)
    x = capture.capture_landmarks(angles, jaw, brow, blink, "A", rng, capture.NO_NOISE)
    tmpl = face.template("A")
    still = procrustes.stabilise(x, face.RIGID, tmpl)
    assert np.abs(still - (tmpl + face.deform(jaw, brow, blink, "A"))).max() < 1e-3


def test_bad_input_raises():
    with pytest.raises(HeadposeError):
        procrustes.generalised_mean_shape(np.full((5, 62, 3), np.nan))
    with pytest.raises(HeadposeError):
        procrustes.kabsch(np.zeros((4, 2)), np.zeros((4, 2)))
    with pytest.raises(HeadposeError):
        procrustes.least_deformed_points(np.zeros((5, 62, 3)), n_points=2)
