"""Listener coupling and the section 6 examples: a phase shift and a shake against a nod."""

import numpy as np
import pytest

from headpose_lib.core.conventions import FPS
from headpose_lib.corpus.stats import STATS, utterance_stats
from headpose_lib.evaluation import coupling, metrics


def _events(rng, n, rate=0.02, width=9):
    """Sparse random impulses smoothed by a bump: a stand-in for prosodic events (n,)."""
    return np.convolve((rng.random(n) < rate).astype(float), np.hanning(width), mode="same")


def _nods_after(events, lag, rng, noise=0.05):
    """A listener nod signal: the events delayed by `lag` frames, widened into nods, plus noise."""
    delayed = np.r_[np.zeros(lag), events[:len(events) - lag]]
    return np.convolve(delayed, np.hanning(15) / 7.5, mode="same") + noise * rng.normal(size=len(events))


def test_lagged_xcorr_finds_a_known_delay():
    rng = np.random.default_rng(0)
    a = np.convolve(rng.normal(size=1000), np.hanning(11), mode="same")
    b = np.r_[np.zeros(7), a[:-7]]  # b[t] = a[t - 7]: b follows a by 7 frames
    lags, r = coupling.lagged_xcorr(a, b, 20)
    np.testing.assert_array_equal(lags, np.arange(-20, 21))
    assert lags[np.argmax(r)] == 7
    assert r.max() == pytest.approx(1.0, abs=1e-9)
    assert r[lags == 0][0] < 0.9
    lags, r = coupling.lagged_xcorr(b, a, 20)  # the other way round: a leads, so the peak is at -7
    assert lags[np.argmax(r)] == -7


def test_coupling_beats_shuffled_events():
    rng = np.random.default_rng(1)
    n, lag = 3000, 18  # 50 s, nods 0.3 s after each event
    events = _events(rng, n)
    coupled = _nods_after(events, lag, rng)
    shuffled = _nods_after(_events(rng, n), lag, rng)  # driven by other events, same statistics
    score, lag_s = coupling.coupling_score(coupled, events, FPS)
    score_shuffled, _ = coupling.coupling_score(shuffled, events, FPS)
    assert score > 0.8
    assert lag_s == pytest.approx(lag / FPS, abs=1.5 / FPS)
    assert score > score_shuffled + 0.5


def test_coupling_ignores_a_listener_that_leads():
    rng = np.random.default_rng(2)
    events = _events(rng, 2000)
    leading = np.r_[events[30:], np.zeros(30)]  # nods half a second before the events
    score, _ = coupling.coupling_score(leading, events, FPS, max_lag_s=0.4)
    assert score < 0.3


def test_prosodic_events_rises_only():
    energy = np.r_[np.zeros(50), np.ones(50), np.zeros(50)]  # an onset at 50, an offset at 100
    ev = coupling.prosodic_events(energy, smooth=5)
    assert ev.shape == (150,)
    assert np.sum(ev * np.arange(150)) / ev.sum() == pytest.approx(50.0)  # centred smoothing: no delay
    np.testing.assert_allclose(ev[48:53], 0.2)  # a 5-frame box
    assert ev.sum() == pytest.approx(1.0)  # one unit rise, spread over the smoothing window
    np.testing.assert_allclose(ev[90:], 0.0)  # the fall into silence is not an event
    features = energy[:, None] + np.linspace(-3, 3, 40)  # (T, 40) log bands, mean = energy
    np.testing.assert_allclose(coupling.prosodic_events(features), coupling.prosodic_events(energy))


def test_phase_shift_breaks_mse_but_keeps_delta_statistics():
    t = np.arange(600)
    nod = 5.0 * np.sin(2 * np.pi * t / 60)  # 1 Hz nodding, whole periods in 600 frames
    track = np.stack([nod, 0.5 * nod, np.zeros_like(nod)], 1)  # (600, 3)
    shifted = coupling.phase_shift(track, 15)  # a quarter period
    np.testing.assert_allclose(shifted[15:], track[:-15])
    _, err = metrics.mse(shifted, track)
    assert err > np.mean(track ** 2)  # worse than predicting no motion at all
    ours, ref = utterance_stats(shifted), utterance_stats(track)  # (kind, stat, axis)
    std, mx, mn, mean = (STATS.index(k) for k in ("std", "max", "min", "mean"))
    np.testing.assert_allclose(ours[:, [mx, mn]], ref[:, [mx, mn]], atol=1e-9)  # extrema exactly the same
    np.testing.assert_allclose(ours[:, std], ref[:, std], rtol=5e-3)  # one delta differs: the wrap seam
    np.testing.assert_allclose(ours[:, mean], ref[:, mean], atol=2e-3)
    edge = coupling.phase_shift(track, 15, mode="edge")
    np.testing.assert_array_equal(edge[:15], np.repeat(track[:1], 15, 0))
    np.testing.assert_array_equal(edge[15:], track[:-15])


def test_cca_scores_a_shake_like_a_nod():
    rng = np.random.default_rng(3)
    t = np.arange(600) / FPS
    speech = np.sin(2 * np.pi * 2.0 * t)  # 2 Hz speech rhythm
    speech_features = np.stack([speech, rng.normal(size=600)], 1)  # (T, 2): the rhythm and an unrelated band
    wobble = 0.1 * rng.normal(size=600)
    nod = np.stack([5 * speech, wobble, wobble], 1)  # (T, 3): nodding in phase with the speech
    shake = np.stack([wobble, 5 * speech, wobble], 1)  # the same movement on the yaw axis: disagreement
    r_nod, r_shake = coupling.cca_first(nod, speech_features), coupling.cca_first(shake, speech_features)
    assert r_nod > 0.99
    assert r_nod == pytest.approx(r_shake, abs=1e-9)
    assert metrics.mse(nod, shake)[1] > 5.0  # yet the motions are not alike
    assert coupling.cca_first(rng.normal(size=(600, 3)), speech_features) < 0.25


def test_cca_still_axis_is_fine():
    t = np.arange(300) / FPS
    s = np.sin(2 * np.pi * 1.5 * t)
    track = np.stack([s, np.zeros_like(s), np.zeros_like(s)], 1)  # yaw and roll never move
    assert coupling.cca_first(track, s) == pytest.approx(1.0, abs=1e-5)


def test_bad_shapes_raise_clear_errors():
    with pytest.raises(ValueError, match="a and b must have the same length, got 10 and 9"):
        coupling.lagged_xcorr(np.zeros(10), np.zeros(9), 2)
    with pytest.raises(ValueError, match="max_lag must be an int in 0..T-2"):
        coupling.lagged_xcorr(np.zeros(10), np.zeros(10), 9)
    with pytest.raises(ValueError, match=r"listener_nod must be a \(T,\) array"):
        coupling.coupling_score(np.zeros((10, 3)), np.zeros(10))
    with pytest.raises(ValueError, match="features must be"):
        coupling.prosodic_events(np.zeros((2, 3, 4)))
    with pytest.raises(ValueError, match="mode must be 'wrap' or 'edge'"):
        coupling.phase_shift(np.zeros((10, 3)), 2, mode="reflect")
    with pytest.raises(TypeError, match="shift_frames must be an int"):
        coupling.phase_shift(np.zeros((10, 3)), 1.5)
    with pytest.raises(ValueError, match="same T"):
        coupling.cca_first(np.zeros((10, 3)), np.zeros((9, 2)))
