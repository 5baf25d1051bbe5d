"""Train / validation / test split: paper fractions, determinism, and no listener-track leak across overlaps."""

from __future__ import annotations

import numpy as np
import pytest

from headpose_lib.core.errors import HeadposeError
from headpose_lib.corpus.load import Utterance
from headpose_lib.corpus.prepare import ensure_splits
from headpose_lib.corpus.splits import (
    PAPER_FRACTIONS,
    SPLITS,
    load_splits,
    make_splits,
    overlap_groups,
    select,
    splits_path,
    track_frames,
)


def _conversation(n_sessions: int = 20, per_session: int = 30, seed: int = 0) -> list[Utterance]:
    """Alternating utterances of 100-400 frames; about a third start before the previous one ends."""
    r = np.random.default_rng(seed)
    out = []
    for s in range(n_sessions):
        t, speaker = 50, "A"
        for u in range(per_session):
            n = int(r.integers(100, 400))
            out.append(Utterance(f"s{s:03d}_u{u:03d}", f"s{s:03d}", speaker, t, t + n))
            overlap = r.random() < 0.35
            t = t + n - int(r.integers(10, 60)) if overlap else t + n + int(r.integers(0, 80))
            speaker = "B" if speaker == "A" else "A"
    return out


def _naive_split(utterances, seed: int = 0) -> dict[str, str]:
    """Shuffle single utterances and cut at 5% and 15%: what the paper's sentence says, ignoring overlaps."""
    order = np.random.default_rng(seed).permutation(len(utterances))
    n_test, n_val = round(0.05 * len(utterances)), round(0.10 * len(utterances))
    return {utterances[i].utt_id: "test" if k < n_test else "val" if k < n_test + n_val else "train"
            for k, i in enumerate(order)}


def _leaks(utterances, assignment) -> int:
    """Frames (session, actor, frame) of a test or validation utterance's tracks found in a training track."""
    train = track_frames(select(utterances, assignment, "train"))
    held = track_frames(select(utterances, assignment, "val") + select(utterances, assignment, "test"))
    return len(train & held)


def test_fractions_close_to_the_paper():
    utts = _conversation()  # (600 utterances)
    a = make_splits(utts, seed=0)
    assert set(a) == {u.utt_id for u in utts} and set(a.values()) == set(SPLITS)
    for name, target in zip(("train", "val", "test"), PAPER_FRACTIONS):
        frac = sum(v == name for v in a.values()) / len(utts)
        assert abs(frac - target) < 0.01, (name, frac)


def test_both_actors_in_every_split():
    utts = _conversation()
    a = make_splits(utts, seed=1)
    for name in SPLITS:
        speakers = [u.speaker for u in select(utts, a, name)]
        assert 0.35 < speakers.count("A") / len(speakers) < 0.65, name


def test_deterministic_and_seeded():
    utts = _conversation()
    assert make_splits(utts, seed=0) == make_splits(list(utts), seed=0)
    assert make_splits(utts, seed=0) == make_splits(list(reversed(utts)), seed=0)  # order of the input is irrelevant
    assert make_splits(utts, seed=0) != make_splits(utts, seed=1)


def test_overlap_groups_are_chains_and_touching_spans_are_separate():
    u = [Utterance("a", "s", "A", 0, 100), Utterance("b", "s", "B", 90, 200), Utterance("c", "s", "A", 190, 300),
         Utterance("d", "s", "B", 300, 400),  # touches c (end 300 is exclusive): no shared frame
         Utterance("e", "t", "A", 0, 100)]    # another session: frames of different sessions never coincide
    groups = [[x.utt_id for x in g] for g in overlap_groups(u)]
    assert groups == [["a", "b", "c"], ["d"], ["e"]]  # a and c share no frame but are chained through b


def test_no_frame_of_a_held_out_utterance_is_in_a_training_track():
    utts = _conversation()
    n_overlapping = sum(len(g) > 1 for g in overlap_groups(utts))
    assert n_overlapping > 100  # the constructed corpus really overlaps, so the check bites
    for seed in range(5):
        a = make_splits(utts, seed=seed)
        assert _leaks(utts, a) == 0
        test, val = track_frames(select(utts, a, "test")), track_frames(select(utts, a, "val"))
        assert not test & val  # test listeners are not used for model selection either


def test_a_naive_per_utterance_split_would_leak():
    utts = _conversation()
    assert _leaks(utts, _naive_split(utts, seed=0)) > 0


def test_tiny_corpus_gets_every_split():
    utts = _conversation(n_sessions=1, per_session=12)
    a = make_splits(utts)
    assert set(a.values()) == set(SPLITS)


def test_bad_fractions_and_duplicate_ids_are_errors():
    utts = _conversation(n_sessions=1, per_session=10)
    with pytest.raises(HeadposeError, match="fractions"):
        make_splits(utts, fractions=(0.8, 0.1, 0.05))
    with pytest.raises(HeadposeError, match="unique"):
        make_splits(utts + utts[:1])


def test_ensure_splits_on_a_corpus(tiny_corpus):
    sp = ensure_splits(tiny_corpus)
    path = splits_path(tiny_corpus)
    assert sp.path == path and path.name == "splits.csv" and path.parent.name == "derived"
    mtime = path.stat().st_mtime_ns
    again = ensure_splits(tiny_corpus)
    assert path.stat().st_mtime_ns == mtime  # current: not rewritten
    assert again.assignment == sp.assignment == load_splits(path).assignment
    assert all(len(sp.of(s)) > 0 for s in SPLITS)
    assert sum(sp.counts().values()) == len(sp.utterances)
    assert _leaks(list(sp.utterances), sp.assignment) == 0
    other = ensure_splits(tiny_corpus, seed=1)
    assert other.path.name == "splits_seed1.csv" and path.stat().st_mtime_ns == mtime
