"""Simulated capture: determinism, the noise knobs, the head drift and the injected failures."""

import numpy as np
import pytest

from headpose_lib.core.conventions import FPS
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.rotation import matrix_to_euler
from headpose_lib.corpus import procrustes
from headpose_lib.synthetic import capture, face


def _motion(n, seed=0):
    """Smooth head motion (n, 3) degrees and jaw, brow, blink (n,)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    phase = 2 * np.pi * rng.uniform(0.2, 0.7, 3) * t[:, None] + rng.uniform(0, 6, 3)  # (n, 3)
    angles = np.array([5.0, 10.0, 4.0]) * np.sin(phase)
    jaw = np.clip(0.3 + 0.3 * np.sin(2 * np.pi * 4.0 * t), 0.0, 1.0)
    brow = np.clip(np.sin(2 * np.pi * 0.3 * t), 0.0, 1.0)
    blink = (np.sin(2 * np.pi * 0.35 * t) > 0.95).astype(float)
    return angles, jaw, brow, blink


def test_shape_dtype_and_determinism():
    m = _motion(300)
    a = capture.capture_landmarks(*m, "A", np.random.default_rng(5))
    b = capture.capture_landmarks(*m, "A", np.random.default_rng(5))
    c = capture.capture_landmarks(*m, "A", np.random.default_rng(6))
    assert a.shape == (300, 62, 3) and a.dtype == np.float32
    assert a.tobytes() == b.tobytes() and a.tobytes() != c.tobytes()
    face_z = a[:, :, 2].mean()
    assert -900.0 < face_z < -700.0  # in front of the camera, which looks along -Z


def test_noise_free_capture_is_exact_and_drift_is_slow():
    angles, jaw, brow, blink = _motion(2000)
    x = capture.capture_landmarks(angles, jaw, brow, blink, "B", np.random.default_rng(1), capture.NO_NOISE)
    r, t = procrustes.recover_rigid(x, face.RIGID, face.template("B"))
    assert np.abs(matrix_to_euler(r) - angles).max() < 1e-3
    drift = t - capture.PIVOT_IN_CAMERA_MM  # (T, 3)
    assert np.abs(drift).max() < 15.0 and np.abs(np.diff(drift, axis=0)).max() < 0.05


def test_translation_and_landmark_noise_levels():
    n = 3000
    zeros = np.zeros(n)
    noise = capture.CaptureNoise(landmark_std_mm=0.0, jitter_deg=(0.0, 0.0, 0.0), translation_std_mm=0.3)
    x = capture.capture_landmarks(np.zeros((n, 3)), zeros, zeros, zeros, "A", np.random.default_rng(2), noise)
    _, t = procrustes.recover_rigid(x, face.RIGID, face.template("A"))
    assert np.allclose(np.diff(t, axis=0).std(0), 0.3 * np.sqrt(2), rtol=0.06)
    noise = capture.CaptureNoise(landmark_std_mm=0.4, depth_factor=2.0, jitter_deg=(0.0, 0.0, 0.0),
                                 translation_std_mm=0.0)
    x = capture.capture_landmarks(np.zeros((n, 3)), zeros, zeros, zeros, "A", np.random.default_rng(3), noise,
                                  drift_mm=0.0)
    err = x - x.mean(0)  # the pose and position are fixed: all that moves is the landmark noise
    assert np.allclose(err.reshape(-1, 3).std(0), [0.4, 0.4, 0.8], rtol=0.03)


def test_jitter_correlation():
    noise = capture.CaptureNoise(jitter_deg=(0.1, 0.2, 0.3), jitter_corr=0.8)
    j = capture.rigid_jitter(50000, noise, np.random.default_rng(4))
    assert np.allclose(j.std(0), [0.1, 0.2, 0.3], rtol=0.06)
    lag1 = [np.corrcoef(j[1:, i], j[:-1, i])[0, 1] for i in range(3)]
    assert np.allclose(lag1, 0.8, atol=0.02)
    d2 = np.diff(j, 2, axis=0).std(0)  # the module docstring's formula
    assert np.allclose(d2, np.array([0.1, 0.2, 0.3]) * np.sqrt(6 - 8 * 0.8 + 2 * 0.64), rtol=0.05)
    with pytest.raises(HeadposeError):
        capture.rigid_jitter(10, capture.CaptureNoise(jitter_corr=1.0), np.random.default_rng(0))


def _stats(angles):
    """Per-utterance statistics of the preparation step: std, |min|/|max|, max |delta 1|, max |delta 2|."""
    return np.array([angles.std(0).max(), np.abs(angles).max(),
                     np.abs(np.diff(angles, axis=0)).max(), np.abs(np.diff(angles, 2, axis=0)).max()])


@pytest.fixture(scope="module")
def clean_utterance():
    angles, jaw, brow, blink = _motion(3000, seed=3)
    x = capture.capture_landmarks(angles, jaw, brow, blink, "A", np.random.default_rng(7))
    pts = procrustes.least_deformed_points(x)
    ref = procrustes.frontal_reference(x, pts)
    return x[1000:1240], pts, ref  # a 4 s utterance


@pytest.mark.parametrize("kind,variant", [(k, v) for k, vs in capture.FAILURE_KINDS.items() for v in vs])
def test_each_failure_makes_statistics_abnormal(clean_utterance, kind, variant):
    x, pts, ref = clean_utterance
    clean = _stats(procrustes.recover_rotation(x, pts, ref))
    assert clean[2] < 2.0 and clean[3] < 3.0
    for seed in range(5):
        before = x.copy()
        bad, desc = capture.inject_failure(x, kind, np.random.default_rng(seed), variant)
        assert np.array_equal(before, x) and bad.dtype == x.dtype and bad.shape == x.shape
        assert desc.startswith(f"{kind}/{variant}")
        s = _stats(procrustes.recover_rotation(bad, pts, ref))
        if variant == "nan":
            assert not np.isfinite(s).all()  # lost frames: NaN in the recovered rotation
        else:
            assert s[2] > 10.0 * clean[2] and s[3] > 10.0 * clean[3] and s[1] > 2.0 * clean[1]


def test_failure_is_deterministic_and_validated():
    x = capture.capture_landmarks(*_motion(100), "B", np.random.default_rng(0))
    for kind in capture.FAILURE_KINDS:
        a, da = capture.inject_failure(x, kind, np.random.default_rng(9))
        b, db = capture.inject_failure(x, kind, np.random.default_rng(9))
        assert a.tobytes() == b.tobytes() and da == db
    with pytest.raises(HeadposeError):
        capture.inject_failure(x, "melt", np.random.default_rng(0))
    with pytest.raises(HeadposeError):
        capture.inject_failure(x, "flip", np.random.default_rng(0), variant="nan")
    with pytest.raises(HeadposeError):
        capture.capture_landmarks(np.zeros((5, 2)), *np.zeros((3, 5)), "A", np.random.default_rng(0))
    with pytest.raises(HeadposeError):
        capture.capture_landmarks(np.zeros((5, 3)), np.zeros(4), np.zeros(5), np.zeros(5), "A",
                                  np.random.default_rng(0))
