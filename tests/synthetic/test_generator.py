"""The synthetic corpus generator: format, determinism, and the known truth."""

import hashlib
import json

import numpy as np
import pytest

from headpose_lib.core import conventions
from headpose_lib.core.seeding import rng
from headpose_lib.corpus.load import load_corpus
from headpose_lib.synthetic import motion, script, truth
from headpose_lib.synthetic.generator import PROFILES, generate


def _digest(root):
    """sha256 of every generated file, by relative path."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and "derived" not in p.parts}


def test_same_seed_gives_identical_bytes(tmp_path, tiny_corpus):
    again = generate(tmp_path / "again", PROFILES["tiny"], seed=3)
    assert _digest(again) == _digest(tiny_corpus)
    other = generate(tmp_path / "other", PROFILES["tiny"], seed=4)
    assert _digest(other) != _digest(tiny_corpus)


def test_corpus_format(tiny_corpus):
    c = load_corpus(tiny_corpus)
    assert c.synthetic and len(c.sessions) == 2
    s = c.sessions[0]
    for actor in "AB":
        lm = s.landmarks(actor)
        assert lm.shape == (s.n_frames, 62, 3) and lm.dtype == np.float32 and np.isfinite(lm).all()
        x = s.audio(actor)
        assert len(x) >= conventions.n_samples_for_frames(s.n_frames) and np.abs(x).max() <= 1.0
    durations = [u.n_frames / conventions.FPS for u in c.utterances]
    assert min(durations) > 1.0 and max(durations) < 11.0
    speakers = [u.speaker for u in s.utterances]
    assert {"A", "B"} <= set(speakers)


def test_utterance_lengths_and_alternation():
    sc = script.draw_session(rng(0, "t"), 200)
    d = sc.utt_end - sc.utt_start
    # drawn 2-10 s (mean 6 s); the speech ends with its last syllable, a little before the drawn end
    assert 1.5 < d.min() and d.max() < 11.0 and 5.0 < d.mean() < 7.0
    switches = np.mean(sc.utt_speaker[1:] != sc.utt_speaker[:-1])
    assert switches > 0.8
    overlaps = np.sum(sc.utt_start[1:] < sc.utt_end[:-1])
    assert 0 < overlaps < 0.3 * len(d)


def test_f0_ranges_follow_the_actors():
    sc = script.draw_session(rng(1, "t"), 20)
    from headpose_lib.synthetic import speech
    t = np.arange(int(sc.duration * 1000)) / 1000
    for actor, (lo, hi) in ((0, (150, 330)), (1, (70, 190))):
        f0 = speech.f0_contour(sc, sc.utt_speaker == actor, script.VOICES["AB"[actor]], t)
        voiced = f0[f0 > 0]
        assert lo < np.median(voiced) < hi


def test_speech_is_louder_than_the_listener_channel(tiny_corpus):
    c = load_corpus(tiny_corpus)
    s = c.sessions[0]
    u = s.utterances[0]
    a0, a1 = (int(f * 16000 * 1001 / 60000) for f in (u.start_frame, u.end_frame))
    spk = s.audio(u.speaker)[a0:a1]
    lis = s.audio(u.listener)[a0:a1]
    assert np.sqrt(np.mean(spk**2)) > 5 * np.sqrt(np.mean(lis**2))


def test_alternatives_share_the_speech_but_not_the_motion(tiny_corpus):
    c = load_corpus(tiny_corpus)
    alt = truth.alternatives(c, "s000", 3, "A")
    assert alt.shape[0] == 3 and not np.allclose(alt[0], alt[1])
    again = truth.alternatives(c, "s000", 3, "A")
    np.testing.assert_array_equal(alt, again)  # reproducible from the corpus seed
    # the speech-linked part is shared: the alternatives' mean follows the recorded truth
    rec = truth.true_pose(c, "s000", "A")
    mean = truth.alternatives(c, "s000", 8, "A").mean(0)
    assert max(np.corrcoef(mean[:, k], rec[:, k])[0, 1] for k in range(3)) > 0.3


def test_redrawing_with_the_corpus_seed_gives_the_stored_truth(tiny_corpus):
    c = load_corpus(tiny_corpus)
    info = truth.generator_info(c)
    sc = truth.script(c, "s001")
    st = truth.styles(c)[1]
    pose, _ = motion.draw_motion(sc, 1, st, c.session("s001").n_frames, rng(info["seed"], "motion", 1, 1))
    np.testing.assert_allclose(pose.astype(np.float32), truth.true_pose(c, "s001", "B"), atol=1e-6)


def test_speech_explains_part_of_the_motion(tiny_corpus):
    ev = truth.explained_variance(load_corpus(tiny_corpus), k=8)
    assert set(ev) == {"speaker_A", "speaker_B", "listener_A", "listener_B"}
    for g in ("speaker_A", "speaker_B"):
        assert ev[g][0] > 0.2 and ev[g].max() < 0.97
    assert max(ev["listener_A"].max(), ev["listener_B"].max()) > 0.05


def test_generator_json_records_the_recipe(tiny_corpus):
    info = json.loads((tiny_corpus / "truth" / "generator.json").read_text())
    assert info["seed"] == 3 and info["profile"]["name"] == "tiny"
    assert set(info["styles"]) == {"0", "1"}


def test_the_speech_explains_the_speakers_fast_yaw_more_than_the_listeners_motion(tiny_corpus):
    c = load_corpus(tiny_corpus)
    level, d1 = truth.explained_variance(c, k=8), truth.explained_variance(c, k=8, order=1)
    for g in ("speaker_A", "speaker_B"):  # the yaw swings with every syllable, and the syllables are in the audio
        assert d1[g][1] > 0.5 and not np.allclose(d1[g], level[g], atol=0.02)
    speakers = np.mean([d1["speaker_A"], d1["speaker_B"]])
    assert speakers > np.mean([d1["listener_A"], d1["listener_B"]]) + 0.2
    with pytest.raises(ValueError, match="order"):
        truth.explained_variance(c, k=2, order=3)
