"""Corpus preparation (paper sections 3.1-3.2): rigid rotation from landmarks, outlier removal, normalisation.

1. For each actor, choose the least deformed landmarks from the data and a frontal reference shape, then
   recover every frame's rotation by Procrustes (Kabsch) alignment (`procrustes.py`). An actor that has
   head pose instead of landmarks is taken as it is.
2. Per utterance and track (the speaker's head and the listener's head), compute std, max, min and mean of
   rotation, delta 1 and delta 2 (`stats.py`); a track whose statistics are far outside those of the
   actor's other tracks (robust z-score above `z_threshold` on any of them) is a failed reconstruction,
   and its utterance is removed.
   Before that, each utterance is judged per role: the speaker role needs the speaker's track present and
   every frame valid (valid_<actor>.npy), the listener role the listener's. An utterance is dropped only for
   the roles it cannot serve (with one tracked partner, every utterance serves one role), and the tracks it
   cannot serve take no part in the statistics. A failed reconstruction removes the whole utterance.
3. Normalise each axis to zero mean and unit standard deviation over all kept tracks (one global mean and
   std per axis), and save the statistics with the prepared corpus. This is the paper's normalisation and
   the units of its Table 1 (`norm="global"`, used for the statistics tables). The models train and are
   scored in the same normalisation fitted on the training split's kept tracks only (`norm="train"`, the
   default), as the features are: a held-out track takes no part in the units it is scored in.

The `kept` column of derived/prepared/utterances.csv says which roles an utterance serves: 1 (both), 0 (none),
or `speaker` / `listener` (that role only).

Everything is written to a temporary folder that replaces derived/prepared/ only when complete.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from headpose_lib.core.atomic import replace_folder, save_npy, write_text
from headpose_lib.core.conventions import ACTORS
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import prepared_dir
from headpose_lib.core.progress import progress
from headpose_lib.corpus import procrustes, stats
from headpose_lib.corpus.load import Corpus, Utterance, load_corpus
from headpose_lib.corpus.splits import Splits, build_splits, csv_text, splits_path

PREPARED_VERSION = 3  # 3: utterances with invalid tracking frames (valid_<actor>.npy) are removed
SAMPLE_FRAMES = 20000  # frames per actor used to choose points and the reference shape
# Failed reconstructions are gross (robust z-scores in the tens to hundreds); natural motion reaches about 10.
Z_THRESHOLD = 15.0
ROLES = ("speaker", "listener")
NORMS = ("train", "global", None)  # the models' normalisation, the paper's (global), degrees


@dataclass
class Prepared:
    """A prepared corpus: rotations per session and actor, kept utterances and normalisation."""

    root: Path
    global_mean: np.ndarray  # (3,) degrees, over every kept track (the paper's normalisation)
    global_std: np.ndarray   # (3,) degrees
    table: list[dict]        # per utterance: utt_id, session, speaker, start_frame, end_frame, kept, max_z, reason

    _poses: dict = field(default_factory=dict, repr=False)  # (session, actor) -> degrees, loaded once
    _kept: dict = field(default_factory=dict, repr=False)   # utt_id -> the kept column
    _train_norm: tuple | None = field(default=None, repr=False)
    _valid: dict | None = field(default=None, repr=False)

    @property
    def corpus_root(self) -> Path:
        """The corpus folder this prepared corpus belongs to (<corpus>/derived/prepared)."""
        return self.root.parent.parent

    @property
    def train_norm(self) -> tuple[np.ndarray, np.ndarray]:
        """The models' normalisation, mean and std (3,) in degrees over the training split's kept tracks."""
        if self._train_norm is None:
            train = ensure_splits(self.corpus_root).of("train")
            frames = np.concatenate([self.track(u, r, norm=None) for u in train for r in self.roles(u)])  # (F, 3)
            self._train_norm = frames.mean(0, dtype=np.float64), frames.std(0, dtype=np.float64)
        return self._train_norm

    @property
    def mean(self) -> np.ndarray:
        """Mean (3,) in degrees of the models' normalisation (`train_norm`)."""
        return self.train_norm[0]

    @property
    def std(self) -> np.ndarray:
        """Standard deviation (3,) in degrees of the models' normalisation (`train_norm`)."""
        return self.train_norm[1]

    def has_track(self, session: str, actor: str) -> bool:
        """Whether the actor has a head track in the session (an untracked partner has none)."""
        return (self.root / f"pose_{session}_{actor}.npy").is_file()

    def pose(self, session: str, actor: str, norm: str | None = "train") -> np.ndarray:
        """Rotation of a whole session (n_frames, 3): in the models' units ("train"), the paper's ("global") or degrees (None)."""
        if norm not in NORMS:
            raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
        key = (session, actor)
        if key not in self._poses:
            if not self.has_track(session, actor):
                raise HeadposeError(self.root / f"pose_{session}_{actor}.npy",
                                    f"actor {actor} has no head track in session {session}")
            x = np.load(self.root / f"pose_{session}_{actor}.npy")
            x.setflags(write=False)
            self._poses[key] = x
        x = self._poses[key]
        if norm is None:
            return x
        mean, std = self.train_norm if norm == "train" else (self.global_mean, self.global_std)
        return (x - mean) / std

    def valid_masks(self) -> dict[tuple[str, str], np.ndarray]:
        """(session, actor) -> which frames (n_frames,) of each tracked head are valid (valid_<actor>.npy)."""
        if self._valid is None:
            corpus = load_corpus(self.corpus_root)
            self._valid = {(s.session_id, a): s.valid(a) for s in corpus.sessions for a in ACTORS
                           if self.has_track(s.session_id, a)}
        return self._valid

    def reference(self, actor: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The actor's frontal reference shape (62, 3) and the chosen points, or None for a pose-only actor."""
        path = self.root / f"reference_{actor}.npy"
        if not path.is_file():
            return None
        points = json.loads((self.root / "prepared.json").read_text())["points"][actor]
        return np.load(path), np.asarray(points)

    def roles(self, utt: Utterance) -> tuple[str, ...]:
        """The roles an utterance serves: ("speaker", "listener"), one of them, or () when it was removed."""
        if not self._kept:
            self._kept.update({r["utt_id"]: r["kept"] for r in self.table})
        k = self._kept.get(utt.utt_id, "0")
        return ROLES if k == "1" else (k,) if k in ROLES else ()

    def usable(self, utt: Utterance, role: str) -> bool:
        """Whether the utterance's track of this role (the speaker's or the listener's head) was kept."""
        return role in self.roles(utt)

    def utterances(self, kept: bool = True, role: str | None = None) -> list[Utterance]:
        """The utterances: kept for some role (default), kept for `role`, or all of them (kept=False)."""
        out = [Utterance(r["utt_id"], r["session"], r["speaker"], int(r["start_frame"]), int(r["end_frame"]))
               for r in self.table if r["kept"] != "0" or not kept]
        return [u for u in out if self.usable(u, role)] if role is not None else out

    def track(self, utt: Utterance, role: str, norm: str | None = "train") -> np.ndarray:
        """The speaker's or the listener's head track (n_frames, 3) of one utterance, in the units `norm` names."""
        actor = utt.speaker if role == "speaker" else utt.listener
        return self.pose(utt.session, actor, norm)[utt.start_frame:utt.end_frame]

    def groups(self, norm: str | None = "train") -> dict[str, list[np.ndarray]]:
        """Tracks of kept utterances by group: speaker_A, speaker_B, listener_A, listener_B (empty without data)."""
        out = {g: [] for g in stats.GROUPS}
        for u in self.utterances():
            for role, actor in (("speaker", u.speaker), ("listener", u.listener)):
                if self.usable(u, role):
                    out[f"{role}_{actor}"].append(self.track(u, role, norm))
        return out


def fingerprint(corpus: Corpus) -> str:
    """A hash of corpus.json, every utterances.csv and valid mask, to tell whether a prepared corpus is current."""
    h = hashlib.sha256((corpus.root / "corpus.json").read_bytes())
    per_role = False  # where masks or untracked actors exist, the per-role rule (v3 removed whole utterances)
    for s in corpus.sessions:
        if not (s.folder / "utterances.csv").is_file():
            raise HeadposeError(s.folder / "utterances.csv", "file is missing")
        h.update((s.folder / "utterances.csv").read_bytes())
        for actor in ACTORS:
            if s.has("valid", actor):
                h.update(s.path("valid", actor).read_bytes())
            per_role |= s.has("valid", actor) or not tracked(s, actor)
    if per_role:
        h.update(b"per-role")
    return h.hexdigest()[:16]


def track_files(corpus: Corpus) -> dict:
    """Each head track (a landmarks or pose file) by size and modification time, as prepared.json records them: the
    fingerprint covers the turns, so tracks imported again under the same turns prepare again (as the feature store
    computes a channel again when its audio file changes)."""
    return {f"{s.session_id}/{kind}_{a}": [st.st_size, st.st_mtime_ns] for s in corpus.sessions for a in ACTORS
            for kind in ("landmarks", "pose") if s.has(kind, a) for st in [s.path(kind, a).stat()]}


def tracked(session, actor: str) -> bool:
    """Whether the actor has a head track (landmarks or pose) in the session."""
    return session.has("landmarks", actor) or session.has("pose", actor)


def validate(corpus: Corpus) -> None:
    """Stop at the first unusable file with a one-line HeadposeError naming it."""
    for s in corpus.sessions:
        s.utterances  # noqa: B018 - parses and checks utterances.csv
        for actor in ACTORS:
            s.check_audio(actor)
            s.valid(actor)  # checks valid_<actor>.npy when there is one
        if not any(tracked(s, a) for a in ACTORS):
            raise HeadposeError(s.folder, "no head track of either actor (landmarks_<actor>.npy or pose_<actor>.npy)")


def _actor_rotations(corpus: Corpus, actor: str, sessions) -> dict[str, np.ndarray]:
    """Recovered rotation (n_frames, 3) degrees per session of one actor."""
    with_landmarks = [s for s in sessions if s.has("landmarks", actor)]
    out = {s.session_id: _checked_pose(s, actor) for s in sessions if not s.has("landmarks", actor) and s.has("pose", actor)}
    if not with_landmarks:
        return out
    per = max(1, SAMPLE_FRAMES // len(with_landmarks))
    sample = []
    for s in with_landmarks:
        lm = _checked_landmarks(s, actor)
        sample.append(lm[np.linspace(0, len(lm) - 1, min(per, len(lm))).astype(int)])
    sample = np.concatenate(sample)  # (F, 62, 3)
    points = procrustes.least_deformed_points(sample)
    reference = procrustes.frontal_reference(sample, points)
    for s in progress(with_landmarks, desc=f"Procrustes, actor {actor}", unit="session"):
        out[s.session_id] = procrustes.recover_rotation(_checked_landmarks(s, actor), points, reference).astype(np.float32)
    out["_points"] = points
    out["_reference"] = reference
    return out


def _checked_landmarks(session, actor: str) -> np.ndarray:
    """Landmarks of a session with NaN rejected."""
    x = session.landmarks(actor)
    if np.isnan(x).any():
        raise HeadposeError(session.path("landmarks", actor), f"{int(np.isnan(x).any(axis=(1, 2)).sum())} frames hold NaN")
    return x


def _checked_pose(session, actor: str) -> np.ndarray:
    """Pose of a session with NaN rejected."""
    x = session.pose(actor)
    if np.isnan(x).any():
        raise HeadposeError(session.path("pose", actor), f"{int(np.isnan(x).any(axis=1).sum())} frames hold NaN")
    return x


def invalid_frames(corpus: Corpus, utterances: list[Utterance]) -> list[dict[str, str]]:
    """Per utterance and actor, why its track cannot be used ("N invalid frames of A", "no track of A"; "" if it can)."""
    masks = {(s.session_id, a): s.valid(a) if tracked(s, a) else None for s in corpus.sessions for a in ACTORS}
    out = []
    for u in utterances:
        why = {}
        for a in ACTORS:
            m = masks[u.session, a]  # (n_frames,) bool, None without a track
            k = 0 if m is None else int((~m[u.start_frame:u.end_frame]).sum())
            why[a] = f"no track of {a}" if m is None else f"{k} invalid frames of {a}" if k else ""
        out.append(why)
    return out


def role_reasons(corpus: Corpus, utterances: list[Utterance]) -> list[dict[str, str]]:
    """Per utterance, why each role cannot use it: {"speaker": reason, "listener": reason}, "" where it can."""
    return [{"speaker": why[u.speaker], "listener": why[u.listener]}
            for u, why in zip(utterances, invalid_frames(corpus, utterances))]


def robust_z(values: np.ndarray) -> np.ndarray:
    """(x - median) / (1.4826 MAD) per column; columns with zero MAD give 0."""
    med = np.median(values, axis=0)
    mad = 1.4826 * np.median(np.abs(values - med), axis=0)
    return np.where(mad > 0, (values - med) / np.where(mad > 0, mad, 1.0), 0.0)


def outlier_features(per_track: np.ndarray) -> np.ndarray:
    """Per-track features for outlier detection from (n, kind, stat, axis) statistics."""
    std = np.log(per_track[:, :, 0, :] + 1e-6).reshape(len(per_track), -1)     # log std of rotation, d1, d2
    ext = np.log(np.maximum(np.abs(per_track[:, 1:, 1, :]), np.abs(per_track[:, 1:, 2, :])) + 1e-6)
    return np.concatenate([std, ext.reshape(len(per_track), -1)], axis=1)


def find_outliers(rotations: dict, utterances: list[Utterance], z_threshold: float, roles: list | None = None):
    """Flag utterances whose speaker or listener track has abnormal statistics: (flags, reasons, largest z).

    roles[i] is the set of roles utterance i serves (default: both); only those tracks are compared.
    """
    flags = np.zeros(len(utterances), dtype=bool)
    reasons = [""] * len(utterances)
    largest = np.zeros(len(utterances))
    for actor in ACTORS:
        for role in ("speaker", "listener"):  # compare each track with the actor's other tracks in that role
            idx = [i for i, u in enumerate(utterances)
                   if (u.speaker == actor) == (role == "speaker") and (roles is None or role in roles[i])]
            if len(idx) < 3:
                continue
            tracks = [rotations[actor][utterances[i].session][utterances[i].start_frame:utterances[i].end_frame] for i in idx]
            z = robust_z(outlier_features(stats.stats_table(tracks)))  # (n, features)
            for i, w in zip(idx, np.abs(z).max(axis=1)):
                largest[i] = max(largest[i], w)
                if w > z_threshold:
                    flags[i] = True
                    reasons[i] = (reasons[i] + "; " if reasons[i] else "") + f"{role} {actor} z={w:.1f}"
    return flags, reasons, largest


def prepare(corpus_path=None, z_threshold: float = Z_THRESHOLD, force: bool = False) -> Prepared:
    """Prepare the corpus into derived/prepared/ (idempotent: a current prepared corpus is reused)."""
    corpus = load_corpus(corpus_path)
    out = prepared_dir(corpus.root)
    fp, tracks = fingerprint(corpus), track_files(corpus)
    if not force and (out / "prepared.json").is_file():
        info = json.loads((out / "prepared.json").read_text())
        if (info.get("fingerprint"), info.get("version"), info.get("z_threshold"), info.get("tracks")) == (
                fp, PREPARED_VERSION, z_threshold, tracks):
            return load_prepared(corpus.root)
    validate(corpus)
    rotations = {a: _actor_rotations(corpus, a, corpus.sessions) for a in ACTORS}
    points = {a: rotations[a].pop("_points", None) for a in ACTORS}
    references = {a: rotations[a].pop("_reference", None) for a in ACTORS}
    utts = corpus.utterances
    dropped = role_reasons(corpus, utts)  # judged first: placeholder frames and missing tracks are not motion
    serves = [tuple(r for r in ROLES if not d[r]) for d in dropped]  # the roles each utterance can serve
    reasons = ["; ".join(d["speaker" if a == u.speaker else "listener"] for a in ACTORS
                         if d["speaker" if a == u.speaker else "listener"]) for u, d in zip(utts, dropped)]
    ok = [i for i, roles in enumerate(serves) if roles]
    ok_flags, ok_reasons, ok_largest = find_outliers(rotations, [utts[i] for i in ok], z_threshold, [serves[i] for i in ok])
    flags, largest = np.array([not roles for roles in serves], dtype=bool), np.zeros(len(utts))
    flags[ok], largest[ok] = ok_flags, ok_largest
    for i, why in zip(ok, ok_reasons):
        reasons[i] = "; ".join(r for r in (reasons[i], why) if r)
    column = ["0" if f else "1" if len(roles) == 2 else roles[0] for f, roles in zip(flags, serves)]  # the kept column
    kept = [u for u, k in zip(utts, column) if k != "0"]
    if not kept:
        raise HeadposeError(corpus.root, "no utterance is left for any role: every one was flagged as a failed "
                                         "reconstruction, or its tracks are missing or hold invalid frames")
    roles_of = {u.utt_id: k for u, k in zip(utts, column)}
    frames = np.concatenate([rotations[a][u.session][u.start_frame:u.end_frame] for u in kept for a in ACTORS
                             if roles_of[u.utt_id] in ("1", "speaker" if a == u.speaker else "listener")])
    mean, std = frames.mean(0), frames.std(0)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".prepared-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes 0700; give the folder the usual permissions
    try:
        for a in ACTORS:
            for sid, x in rotations[a].items():
                save_npy(tmp / f"pose_{sid}_{a}.npy", x.astype(np.float32))
            if references[a] is not None:  # the frontal reference shape that zero rotation means
                save_npy(tmp / f"reference_{a}.npy", references[a])
        with (tmp / "utterances.csv").open("w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(["utt_id", "session", "speaker", "start_frame", "end_frame", "kept", "max_z", "reason"])
            for u, k, z, why in zip(utts, column, largest, reasons):
                w.writerow([u.utt_id, u.session, u.speaker, u.start_frame, u.end_frame, k, f"{z:.2f}", why])
        write_text(tmp / "norm.json", json.dumps({"mean_deg": mean.tolist(), "std_deg": std.tolist(),
                                                  "axes": list(stats.AXES), "n_frames": int(len(frames))}, indent=1))
        info = {"version": PREPARED_VERSION, "fingerprint": fp, "z_threshold": z_threshold, "tracks": tracks,
                "points": {a: None if p is None else p.tolist() for a, p in points.items()},
                "n_utterances": len(utts), "n_kept": len(kept)}
        write_text(tmp / "prepared.json", json.dumps(info, indent=1))  # last: marks the folder complete
        replace_folder(tmp, out)  # one atomic step: a crash leaves the old or the new folder, each complete
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return load_prepared(corpus.root)


def load_prepared(corpus_path=None) -> Prepared:
    """Open derived/prepared/ of a corpus (run `prepare` first)."""
    root = prepared_dir(corpus_path)
    if not (root / "prepared.json").is_file():
        raise HeadposeError(root, "not prepared yet (run `headpose corpus prepare` or prepare())")
    norm = json.loads((root / "norm.json").read_text())
    with (root / "utterances.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    return Prepared(root, np.asarray(norm["mean_deg"]), np.asarray(norm["std_deg"]), table)


def ensure_prepared(corpus_path=None) -> Prepared:
    """The prepared corpus, prepared first if it is not yet (the corpus itself must exist: see `headpose corpus`)."""
    return prepare(corpus_path)


def ensure_splits(corpus_path=None, seed: int = 0) -> Splits:
    """The paper's split of the prepared corpus's kept utterances, saved as derived/splits.csv (idempotent)."""
    prepared = ensure_prepared(corpus_path)
    path = splits_path(corpus_path, seed)
    utterances = prepared.utterances()  # kept for some role
    splits = build_splits(utterances, seed)
    text = csv_text(splits)
    if not (path.is_file() and path.read_text() == text):  # rewritten only when the utterances or the code changed
        write_text(path, text)
    return Splits(splits.utterances, splits.assignment, splits.group, seed, path,
                  {u.utt_id: prepared.roles(u) for u in utterances})
