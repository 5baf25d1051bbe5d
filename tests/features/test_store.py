"""Feature cache: shapes on motion frames, reuse of a current cache, and a normalisation from training speech only."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import features_dir
from headpose_lib.corpus.audio import load_audio, write_wav
from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import ensure_splits, load_prepared
from headpose_lib.features.filterbank import FeatureNorm, frame_instants
from headpose_lib.features.store import MANIFEST, NORM, channel_features, ensure_features, load_features


def _mtimes(folder) -> dict[str, int]:
    """mtime of every file in a folder."""
    return {p.name: p.stat().st_mtime_ns for p in sorted(folder.iterdir()) if p.is_file()}


def _scramble(corpus_root, utt, seed: int) -> None:
    """Replace the speaker's audio inside an utterance (300 samples in from each end) by loud noise."""
    session = load_corpus(corpus_root).session(utt.session)
    path = session.path("audio", utt.speaker)
    x = load_audio(path)  # (n,)
    a, b = frame_instants(utt.end_frame + 1)[[utt.start_frame, utt.end_frame]] + np.array([300, -300])
    x[a:b] = 0.5 * np.random.default_rng(seed).standard_normal(b - a).astype(np.float32)
    write_wav(path, x)
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a visibly newer file, whatever the clock


def test_shapes_match_motion_frames(tiny_corpus):
    store = ensure_features(tiny_corpus)
    prepared, corpus = load_prepared(tiny_corpus), load_corpus(tiny_corpus)
    for s in corpus.sessions:
        for actor in "AB":
            x = store.session(s.session_id, actor, normalised=False)  # (n_frames, 40)
            assert x.shape == (s.n_frames, 40) and x.dtype == np.float32
            assert np.load(store.path(s.session_id, actor)).dtype == np.float32
    for u in prepared.utterances():
        assert store.utterance(u).shape == (len(prepared.track(u, "speaker")), 40) == (u.n_frames, 40)
    u = prepared.utterances()[1]
    direct = channel_features(corpus.session(u.session), u.speaker)[u.start_frame:u.end_frame]  # (n, 40)
    np.testing.assert_array_equal(store.utterance(u, normalised=False), direct)  # audio frame k is motion frame k


def test_second_call_reuses_the_cache(corpus_copy):
    ensure_features(corpus_copy)
    folder = features_dir(corpus_copy)
    before = _mtimes(folder)
    assert {MANIFEST, NORM, "s000_A.npy", "s001_B.npy"} <= set(before)
    ensure_features(corpus_copy)
    assert _mtimes(folder) == before  # nothing recomputed or rewritten
    audio = load_corpus(corpus_copy).session("s001").path("audio", "B")
    st = audio.stat()
    os.utime(audio, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # looks edited: only that channel is redone
    ensure_features(corpus_copy)
    after = _mtimes(folder)
    assert after["s001_B.npy"] != before["s001_B.npy"] and after["s000_A.npy"] == before["s000_A.npy"]
    (folder / MANIFEST).unlink()  # an interrupted run: everything is recomputed
    ensure_features(corpus_copy)
    assert all(_mtimes(folder)[k] != after[k] for k in ("s000_A.npy", "s000_B.npy", "s001_A.npy"))


def test_training_speech_is_normalised(tiny_corpus):
    store = ensure_features(tiny_corpus)
    train = ensure_splits(tiny_corpus).of("train")
    x = np.concatenate([store.utterance(u) for u in train])  # (n_train_frames, 40)
    assert store.norm.n_frames == len(x) == sum(u.n_frames for u in train)
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=1e-4)
    np.testing.assert_allclose(x.std(axis=0), 1.0, atol=1e-4)
    saved = FeatureNorm.load(features_dir(tiny_corpus) / NORM)  # what prediction on new audio will use
    np.testing.assert_array_equal(saved.mean, store.norm.mean)
    np.testing.assert_array_equal(saved.std, store.norm.std)
    assert load_features(tiny_corpus).manifest == store.manifest


def test_held_out_audio_does_not_touch_the_normalisation(corpus_copy):
    store = ensure_features(corpus_copy)
    sp = ensure_splits(corpus_copy)
    norm_text = (features_dir(corpus_copy) / NORM).read_text()
    held = sp.of("test") + sp.of("val")
    before = [store.utterance(u, normalised=False) for u in held]
    for i, u in enumerate(held):
        _scramble(corpus_copy, u, seed=i)
    store = ensure_features(corpus_copy)
    for u, x in zip(held, before):
        assert np.abs(store.utterance(u, normalised=False) - x).max() > 1.0  # the held-out audio did change
    assert (features_dir(corpus_copy) / NORM).read_text() == norm_text  # and the normalisation did not
    _scramble(corpus_copy, sp.of("train")[0], seed=99)  # control: training speech does move it
    assert ensure_features(corpus_copy).norm.mean.tolist() != json.loads(norm_text)["mean"]


def test_missing_cache_is_a_clear_error(corpus_copy):
    with pytest.raises(HeadposeError, match="ensure_features"):
        load_features(corpus_copy)
