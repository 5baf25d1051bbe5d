"""The paper's 85% / 10% / 5% train / validation / test split by utterance (sections 5 and 7), without leaks.

Section 7: "for each speaker, the corresponding listener is not involved in training or selection". Every
utterance uses two head tracks over its span of frames, the speaker's and the listener's (the other actor's
head over the same frames). Utterances can overlap in time (overlapping talk), and then a test utterance's
listener track shares frames with its neighbour's speaker track. So we first join utterances whose spans
overlap into groups (connected chains within a session, `overlap_groups`) and split whole groups: no frame
(session, actor, frame) of either track of a validation or test utterance is in any training utterance's
tracks, and none of a test utterance's is in a validation one's.

The groups are shuffled with `seeding.rng(seed, "splits")`, interleaved by the first speaker of each group so
both actors appear in every split ("randomly and fairly selected"), and cut where the running count of
utterances passes 5% (test) and 15% (test + validation); the rest is training. The split of a corpus is made
from the prepared corpus's kept utterances and saved as derived/splits.csv (`prepare.ensure_splits`).

With one tracked partner (or a track with invalid frames) an utterance serves only some roles
(`Prepared.roles`): the split is made over every utterance that serves a role, and `Splits.of(split, role)`
gives the ones a speaker or listener model can use. A setup left without data raises `NoData`.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from headpose_lib.core.atomic import write_text
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import derived_dir
from headpose_lib.core.seeding import rng
from headpose_lib.corpus.load import Utterance

SPLITS = ("train", "val", "test")
PAPER_FRACTIONS = (0.85, 0.10, 0.05)  # "split 85% for training, 10% for validation and 5% for testing"
COLUMNS = ("utt_id", "session", "speaker", "start_frame", "end_frame", "group", "split")


class NoData(HeadposeError):
    """A setup, split or table cell that has no utterances on this corpus (say, the untracked partner's roles)."""


def overlap_groups(utterances: Iterable[Utterance]) -> list[list[Utterance]]:
    """Utterances joined into groups whose spans overlap in a chain, within a session, in time order."""
    groups: list[list[Utterance]] = []
    by_session: dict[str, list[Utterance]] = {}
    for u in utterances:
        by_session.setdefault(u.session, []).append(u)
    for session in sorted(by_session):
        end = None
        for u in sorted(by_session[session], key=lambda u: (u.start_frame, u.end_frame, u.utt_id)):
            if end is not None and u.start_frame < end:  # shares a frame with the group so far
                groups[-1].append(u)
                end = max(end, u.end_frame)
            else:
                groups.append([u])
                end = u.end_frame
    return groups


def _fair_order(groups: list[list[Utterance]], r: np.random.Generator) -> list[list[Utterance]]:
    """Groups shuffled within each first speaker, then interleaved so every prefix holds both in proportion."""
    strata: dict[str, list[list[Utterance]]] = {}
    for g in groups:
        strata.setdefault(g[0].speaker, []).append(g)
    keyed = []
    for speaker in sorted(strata):
        members = strata[speaker]
        order = r.permutation(len(members))
        ties = r.random(len(members))
        for rank, i in enumerate(order):
            keyed.append(((rank + 0.5) / len(members), ties[rank], members[i]))  # systematic position in [0, 1)
    keyed.sort(key=lambda k: (k[0], k[1]))
    return [g for _, _, g in keyed]


def make_splits(utterances: Iterable[Utterance], seed: int = 0,
                fractions: tuple[float, float, float] = PAPER_FRACTIONS) -> dict[str, str]:
    """Assign every utterance to "train", "val" or "test" by overlap group; {utt_id: split}."""
    utterances = list(utterances)
    if len({u.utt_id for u in utterances}) != len(utterances):
        raise HeadposeError(None, "utterance ids must be unique to split them")
    f = np.asarray(fractions, dtype=np.float64)  # (3,) train, val, test
    if f.shape != (3,) or (f < 0).any() or abs(f.sum() - 1.0) > 1e-9:
        raise HeadposeError(None, f"fractions must be three non-negative numbers summing to 1, got {fractions}")
    groups = _fair_order(overlap_groups(utterances), rng(seed, "splits"))
    n = len(utterances)
    cut_test, cut_val = f[2] * n, (f[2] + f[1]) * n  # in utterances, counted from the start of the order
    names, done = [], 0
    for g in groups:
        middle = done + len(g) / 2  # a group goes where its middle falls
        names.append("test" if middle < cut_test else "val" if middle < cut_val else "train")
        done += len(g)
    # a tiny corpus still gets one group in each split that was asked for, when it has enough groups
    for name, frac in (("test", f[2]), ("val", f[1])):
        j = next((k for k, s in enumerate(names) if s == "train"), None)
        if frac > 0 and name not in names and len(groups) > 2 and j is not None:
            names[j] = name
    return {u.utt_id: name for g, name in zip(groups, names) for u in g}


def select(utterances: Iterable[Utterance], assignment: dict[str, str], split: str) -> list[Utterance]:
    """The utterances of one split, in their given order."""
    if split not in SPLITS:
        raise KeyError(f"split must be one of {SPLITS}, got {split!r}")
    return [u for u in utterances if assignment.get(u.utt_id) == split]


def track_frames(utterances: Iterable[Utterance]) -> set[tuple[str, str, int]]:
    """Every (session, actor, frame) of the speaker and listener tracks of some utterances."""
    return {(u.session, actor, k) for u in utterances for actor in (u.speaker, u.listener)
            for k in range(u.start_frame, u.end_frame)}


@dataclass(frozen=True)
class Splits:
    """A split of a corpus's utterances, with the overlap group of each."""

    utterances: tuple[Utterance, ...]
    assignment: dict[str, str]  # utt_id -> "train" | "val" | "test"
    group: dict[str, int]       # utt_id -> overlap group index
    seed: int
    path: Path | None = None
    roles: dict | None = None   # utt_id -> the roles it serves (Prepared.roles); None: both roles, every utterance

    def of(self, split: str, role: str | None = None) -> list[Utterance]:
        """The utterances of "train", "val" or "test"; with a role, only those whose track of that role was kept."""
        out = select(self.utterances, self.assignment, split)
        if role is None or self.roles is None:
            return out
        return [u for u in out if role in self.roles[u.utt_id]]

    def __getitem__(self, utt_id: str) -> str:
        """The split of one utterance id."""
        return self.assignment[utt_id]

    def counts(self) -> dict[str, int]:
        """Number of utterances per split."""
        return {s: len(self.of(s)) for s in SPLITS}


def splits_path(corpus=None, seed: int = 0) -> Path:
    """derived/splits.csv for seed 0, derived/splits_seed{seed}.csv for another seed."""
    return derived_dir(corpus) / ("splits.csv" if seed == 0 else f"splits_seed{seed}.csv")


def build_splits(utterances: Iterable[Utterance], seed: int = 0,
                 fractions: tuple[float, float, float] = PAPER_FRACTIONS) -> Splits:
    """A Splits object for these utterances (not saved)."""
    utterances = tuple(utterances)
    group = {u.utt_id: i for i, g in enumerate(overlap_groups(utterances)) for u in g}
    return Splits(utterances, make_splits(utterances, seed, fractions), group, seed)


def csv_text(splits: Splits) -> str:
    """The splits.csv text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for u in splits.utterances:
        w.writerow([u.utt_id, u.session, u.speaker, u.start_frame, u.end_frame, splits.group[u.utt_id],
                    splits.assignment[u.utt_id]])
    return buf.getvalue()


def load_splits(path: str | Path, seed: int = 0) -> Splits:
    """Read a splits.csv."""
    path = Path(path)
    if not path.is_file():
        raise HeadposeError(path, "splits file is missing (ensure_splits() makes it)")
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != COLUMNS:
            raise HeadposeError(path, f"columns {reader.fieldnames}, expected {list(COLUMNS)}")
        rows = list(reader)
    try:
        utts = tuple(Utterance(r["utt_id"], r["session"], r["speaker"], int(r["start_frame"]), int(r["end_frame"]))
                     for r in rows)
        group = {r["utt_id"]: int(r["group"]) for r in rows}
    except ValueError:
        raise HeadposeError(path, "frames and groups must be integers") from None
    bad = [r["split"] for r in rows if r["split"] not in SPLITS]
    if bad:
        raise HeadposeError(path, f"unknown split {bad[0]!r}, expected one of {SPLITS}")
    return Splits(utts, {r["utt_id"]: r["split"] for r in rows}, group, seed, path)

