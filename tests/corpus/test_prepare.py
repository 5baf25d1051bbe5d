"""Corpus preparation: rigid recovery, outlier removal, normalisation, and bad input."""

import json

import numpy as np
import pytest

from headpose_lib.core.errors import HeadposeError
from headpose_lib.corpus import prepare
from headpose_lib.corpus.load import load_corpus
from headpose_lib.synthetic import truth


def test_recovered_rotation_matches_the_truth(tiny_corpus):
    p = prepare.prepare(tiny_corpus)
    c = load_corpus(tiny_corpus)
    bad = truth.failed_utterances(c)
    for s in c.sessions:
        for actor in "AB":
            err = truth.recovery_error(c, p, s.session_id, actor)  # (n_frames, 3)
            good = [err[u.start_frame:u.end_frame] for u in s.utterances if u.utt_id not in bad]
            per_utt = [np.sqrt((e ** 2).mean()) for e in good]
            assert np.median(per_utt) < 0.05 and max(per_utt) < 0.15  # degrees


def test_outliers_found_with_precision_and_recall(faulty_corpus):
    p = prepare.prepare(faulty_corpus)
    removed = {r["utt_id"] for r in p.table if r["kept"] == "0"}
    injected = truth.failed_utterances(load_corpus(faulty_corpus))
    assert len(injected) >= 5
    tp = len(removed & injected)
    assert tp / len(injected) == 1.0          # recall
    assert tp / len(removed) >= 0.8           # precision


def test_normalisation_statistics_saved(tiny_corpus):
    p = prepare.prepare(tiny_corpus)
    norm = json.loads((p.root / "norm.json").read_text())
    frames = np.concatenate([t for ts in p.groups().values() for t in ts])
    np.testing.assert_allclose(frames.mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(frames.std(0), 1, atol=1e-4)
    np.testing.assert_allclose(norm["std_deg"], p.std)


def test_prepare_is_idempotent(tiny_corpus):
    p = prepare.prepare(tiny_corpus)
    stamp = (p.root / "prepared.json").stat().st_mtime_ns
    prepare.prepare(tiny_corpus)
    assert (p.root / "prepared.json").stat().st_mtime_ns == stamp


def _break(root, how):
    s = root / "sessions" / "s001"
    if how == "missing":
        (s / "landmarks_A.npy").unlink()
        return "landmarks_A.npy"
    if how == "unreadable_audio":
        (s / "audio_B.wav").write_bytes(b"RIFF garbage")
        return "audio_B.wav"
    if how == "short_audio":
        data = (s / "audio_B.wav").read_bytes()
        import wave
        with wave.open(str(s / "audio_B.wav"), "wb") as w:
            w.setnchannels(1), w.setsampwidth(2), w.setframerate(16000)
            w.writeframes(data[44:44 + 32000])
        return "audio_B.wav"
    x = np.load(s / "landmarks_B.npy")
    if how == "nan":
        x[5, 3, 1] = np.nan
    elif how == "inf":
        x[7, 0, 0] = np.inf
    elif how == "wrong_length":
        x = x[:-10]
    np.save(s / "landmarks_B.npy", x)
    return "landmarks_B.npy"


@pytest.mark.parametrize("how", ["missing", "unreadable_audio", "short_audio", "nan", "inf", "wrong_length"])
def test_bad_corpus_gives_one_line_error_and_writes_nothing(corpus_copy, how):
    name = _break(corpus_copy, how)
    with pytest.raises(HeadposeError) as err:
        prepare.prepare(corpus_copy)
    msg = str(err.value)
    assert name in msg and "\n" not in msg
    assert not (corpus_copy / "derived" / "prepared").exists()
    leftovers = list((corpus_copy / "derived").glob(".prepared-*")) if (corpus_copy / "derived").exists() else []
    assert not leftovers


def test_failed_prepare_keeps_the_previous_result(corpus_copy):
    good = prepare.prepare(corpus_copy)
    before = (good.root / "norm.json").read_bytes()
    _break(corpus_copy, "nan")
    with pytest.raises(HeadposeError):
        prepare.prepare(corpus_copy, force=True)
    assert (good.root / "norm.json").read_bytes() == before


def test_missing_corpus_json(tmp_path):
    with pytest.raises(HeadposeError, match="corpus.json"):
        prepare.prepare(tmp_path)
