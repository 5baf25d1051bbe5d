"""Corpus preparation: rigid recovery, outlier removal, normalisation, and bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from headpose_lib.core.errors import HeadposeError
from headpose_lib.corpus import prepare
from headpose_lib.corpus.load import load_corpus
from headpose_lib.synthetic import truth
from tests.faults import full_disk, snapshot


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
    frames = np.concatenate([t for ts in p.groups(norm="global").values() for t in ts])
    np.testing.assert_allclose(frames.mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(frames.std(0), 1, atol=1e-4)
    np.testing.assert_allclose(norm["std_deg"], p.global_std)


def test_the_models_normalisation_is_fitted_on_the_training_split_only(tiny_corpus):
    p, split = prepare.prepare(tiny_corpus), prepare.ensure_splits(tiny_corpus)
    train = [p.track(u, r) for u in split.of("train") for r in p.roles(u)]  # default: the models' units
    frames = np.concatenate(train)  # (F, 3)
    np.testing.assert_allclose(frames.mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(frames.std(0), 1, atol=1e-4)
    assert not np.allclose(p.mean, p.global_mean, rtol=0, atol=1e-6)  # the held-out tracks moved the global one
    shifted = prepare.load_prepared(tiny_corpus)  # held-out frames moved by 100 degrees leave the models' units alone
    for u in split.of("val") + split.of("test"):
        for a in "AB":
            if p.has_track(u.session, a):
                x = shifted._poses.get((u.session, a), p.pose(u.session, a, norm=None)).copy()  # (n_frames, 3)
                x[u.start_frame:u.end_frame] += 100.0
                shifted._poses[(u.session, a)] = x
    np.testing.assert_allclose(shifted.train_norm[0], p.train_norm[0])
    np.testing.assert_allclose(shifted.train_norm[1], p.train_norm[1])
    with pytest.raises(ValueError, match="norm must be one of"):
        p.track(split.of("train")[0], "speaker", norm="degrees")


def test_prepare_is_idempotent(tiny_corpus):
    p = prepare.prepare(tiny_corpus)
    stamp = (p.root / "prepared.json").stat().st_mtime_ns
    prepare.prepare(tiny_corpus)
    assert (p.root / "prepared.json").stat().st_mtime_ns == stamp


def test_tracks_imported_again_under_the_same_turns_prepare_again(corpus_copy):
    """The fingerprint covers the turns; a changed landmarks file (a track imported again) makes the poses again."""
    session = load_corpus(corpus_copy).sessions[0]
    before = prepare.prepare(corpus_copy).pose(session.session_id, "A", norm=None).copy()  # (T, 3) degrees
    path = session.path("landmarks", "A")
    lm = np.load(path)  # (T, n_landmarks, 3)
    a = np.radians(10.0) * np.sin(np.arange(len(lm)) / 30.0)  # (T,) a yaw swing on top of the recorded motion
    c, s = np.cos(a), np.sin(a)
    yaw = np.stack([np.stack([c, 0 * c, s], -1), np.stack([0 * c, 1 + 0 * c, 0 * c], -1), np.stack([-s, 0 * c, c], -1)], 1)
    np.save(path, np.einsum("tij,tnj->tni", yaw, lm).astype(lm.dtype))  # the same frames, another head motion
    after = prepare.prepare(corpus_copy)
    assert prepare.fingerprint(load_corpus(corpus_copy)) == json.loads((after.root / "prepared.json").read_text())["fingerprint"]
    yaw = after.pose(session.session_id, "A", norm=None)[:, 1] - before[:, 1]  # (T,)
    assert np.corrcoef(yaw, np.sin(np.arange(len(lm)) / 30.0))[0, 1] > 0.9  # the swing is in the prepared poses
    stamp = (after.root / "prepared.json").stat().st_mtime_ns
    prepare.prepare(corpus_copy)  # and the corpus is current again
    assert (after.root / "prepared.json").stat().st_mtime_ns == stamp


def _break(root, how):
    s = root / "sessions" / "s001"
    if how == "missing":
        (s / "utterances.csv").unlink()
        return "utterances.csv"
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


def test_a_prepare_whose_disk_fills_up_midway_keeps_the_previous_result(corpus_copy):
    prepare.prepare(corpus_copy)
    before = snapshot(corpus_copy / "derived")
    with full_disk(limit=8 * 1024), pytest.raises(OSError):  # each pose file is larger: the first write fails
        prepare.prepare(corpus_copy, force=True, z_threshold=14.0)
    assert snapshot(corpus_copy / "derived") == before  # the old prepared folder, and no temporary folder


# Runs prepare(force=True) in a child process that dies (os._exit, no cleanup, as in a power cut) just before its
# k-th rename, replace or rmtree of a folder directly inside derived/: the final swap's steps, whatever they are.
CRASH = """
import os, shutil, sys
from pathlib import Path
from headpose_lib.corpus import prepare

root, k = Path(sys.argv[1]), int(sys.argv[2])
calls = []

def dies_before(fn):
    def wrapped(*args, **kwargs):
        if any(isinstance(a, (str, os.PathLike)) and Path(a).parent == root / "derived" for a in args):
            calls.append(fn)
            if len(calls) == k:
                os._exit(70)
        return fn(*args, **kwargs)
    return wrapped

os.rename, os.replace, shutil.rmtree = dies_before(os.rename), dies_before(os.replace), dies_before(shutil.rmtree)
prepare.prepare(root, force=True, z_threshold=14.0)
"""


def test_a_crash_at_any_step_of_the_final_swap_leaves_a_complete_prepared_folder(corpus_copy):
    old = prepare.prepare(corpus_copy)
    folder = old.root
    states = {"old": {k: v for k, v in snapshot(folder).items()}}
    for k in range(1, 8):
        rc = subprocess.run([sys.executable, "-c", CRASH, str(corpus_copy), str(k)], capture_output=True).returncode
        assert rc in (0, 70)
        state = snapshot(folder) if folder.is_dir() else {}
        info = json.loads(state.get("prepared.json", b"{}"))
        assert info.get("z_threshold") in (15.0, 14.0), f"no complete prepared folder after a crash at step {k}"
        states["new" if rc == 0 else f"crash {k}"] = state
        if rc == 0:
            break
        prepare.prepare(corpus_copy, force=True)  # back to the old result for the next crash point
    assert "new" in states and len(states) >= 3  # crashes at two steps or more were tried
    assert all(s in (states["old"], states["new"]) for s in states.values())  # old and complete, or new and complete
    assert prepare.load_prepared(corpus_copy).table == prepare.prepare(corpus_copy, z_threshold=14.0).table


def test_missing_corpus_json(tmp_path):
    with pytest.raises(HeadposeError, match="corpus.json"):
        prepare.prepare(tmp_path)


def test_an_untracked_actor_serves_no_role(corpus_copy):
    (corpus_copy / "sessions" / "s001" / "landmarks_A.npy").unlink()  # actor A is not tracked in s001
    p = prepare.prepare(corpus_copy)
    assert not p.has_track("s001", "A") and p.has_track("s001", "B") and p.has_track("s000", "A")
    with pytest.raises(HeadposeError, match="no head track"):
        p.pose("s001", "A")
    for r in p.table:
        u = next(v for v in p.utterances(kept=False) if v.utt_id == r["utt_id"])
        if r["session"] == "s001" and r["kept"] != "0":  # only B's role is left: speaker of B's turns, else listener
            assert r["kept"] == ("speaker" if u.speaker == "B" else "listener") and "no track of A" in r["reason"]
            assert p.roles(u) == (r["kept"],)
    groups = p.groups(norm="global")
    assert any(u.session == "s001" for u in p.utterances())
    assert sum(len(v) for v in groups.values()) == sum(len(p.roles(u)) for u in p.utterances())
    frames = np.concatenate([t for ts in groups.values() for t in ts])  # normalisation over the kept tracks only
    np.testing.assert_allclose(frames.mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(frames.std(0), 1, atol=1e-4)
