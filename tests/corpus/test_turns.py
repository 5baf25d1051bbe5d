"""Turns from the audio: voice activity with hysteresis on each actor's channel, gap closing, overlap, minimum length."""

import numpy as np

from headpose_lib.core.conventions import FRAME_TIME, SAMPLE_RATE
from headpose_lib.corpus.turns import VadConfig, detect_turns, hysteresis

SECONDS = 30.0
TRUE = [("A", 1.0, 5.0), ("B", 6.0, 9.5), ("A", 10.0, 14.0), ("B", 13.5, 18.0), ("A", 19.0, 19.5), ("B", 21.0, 27.0)]


def _channels(bleed: float = 0.0, pause: tuple | None = (2.0, 2.3)):
    """Two noisy 16 kHz channels with bursts of 'speech' (tones) at TRUE, optionally leaking into each other."""
    r = np.random.default_rng(0)
    t = np.arange(int(SECONDS * SAMPLE_RATE)) / SAMPLE_RATE
    own = {a: np.zeros_like(t) for a in "AB"}
    for a, s, e in TRUE:
        on = (t >= s) & (t < e)
        if a == "A" and pause is not None:
            on &= ~((t >= pause[0]) & (t < pause[1]))  # a breath inside A's first turn
        own[a] += np.where(on, 0.3 * np.sin(2 * np.pi * (180 if a == "A" else 130) * t), 0.0)
    return {a: own[a] + bleed * own["B" if a == "A" else "A"] + 0.001 * r.standard_normal(len(t)) for a in "AB"}


def _frames(s):
    return round(s / FRAME_TIME)


def test_turns_follow_each_channel_and_drop_short_ones():
    n = int(SECONDS / FRAME_TIME)
    turns, _ = detect_turns(_channels(), n, VadConfig(overlap="keep"))
    expected = [(a, s, e) for a, s, e in TRUE if e - s >= 1.0]  # the 0.5 s turn is dropped
    assert [t[0] for t in turns] == [a for a, _, _ in expected]  # the 0.3 s breath is closed, not a new turn
    for (a, s, e), (da, ds, de) in zip(expected, turns):
        assert abs(ds - _frames(s)) <= 2 and abs(de - _frames(e)) <= 2


def test_overlap_keep_keeps_overlapping_talk():
    n = int(SECONDS / FRAME_TIME)
    keep, _ = detect_turns(_channels(), n, VadConfig(overlap="keep"))
    a2 = [t for t in keep if t[0] == "A"][1]
    b2 = [t for t in keep if t[0] == "B"][1]
    assert abs((a2[2] - b2[1]) - (_frames(14.0) - _frames(13.5))) <= 3  # they overlap by 0.5 s, as recorded


def test_louder_removes_crosstalk():
    n = int(SECONDS / FRAME_TIME)
    leaky = _channels(bleed=0.1)  # each microphone hears the partner 20 dB down
    keep, _ = detect_turns(leaky, n, VadConfig(overlap="keep"))
    louder, _ = detect_turns(leaky, n, VadConfig(overlap="louder"))
    assert len(keep) > len([t for t in TRUE if t[2] - t[1] >= 1.0])  # the partner's voice makes turns of its own
    assert [t[0] for t in louder] == [a for a, s, e in TRUE if e - s >= 1.0]


def test_gap_closing_setting():
    n = int(SECONDS / FRAME_TIME)
    merged, _ = detect_turns(_channels(pause=(2.0, 2.3)), n, VadConfig(gap_s=0.6, overlap="keep"))
    split, _ = detect_turns(_channels(pause=(2.0, 2.3)), n, VadConfig(gap_s=0.1, overlap="keep"))
    assert len(split) == len(merged) + 1


def test_hysteresis_needs_the_on_threshold():
    level = np.array([0, 9, 9, 9, 0, 9, 16, 9, 9, 0], float)
    np.testing.assert_array_equal(hysteresis(level, 15, 8), [0, 0, 0, 0, 0, 1, 1, 1, 1, 0])
