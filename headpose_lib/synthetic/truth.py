"""The generator's known truth: true rotations, latent events and true alternative motions for the same speech.

Only a synthetic corpus has it (`Corpus.synthetic`). An alternative redraws the head motion of a session from
its stored script with a new motion seed, so the K alternatives are K samples of p(motion | speech): their
mean is the conditional mean (the best any predictor can do in mean squared error) and their spread is
the true diversity a generative model should reproduce.
"""

from __future__ import annotations

import csv
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from headpose_lib.core.conventions import ACTORS
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.seeding import rng
from headpose_lib.corpus.load import Corpus, Utterance
from headpose_lib.synthetic import motion
from headpose_lib.synthetic.script import Script


def _truth_dir(corpus: Corpus) -> Path:
    """The truth/ folder, or a clear error for a corpus without one."""
    if not corpus.synthetic:
        raise HeadposeError(corpus.root / "truth", "this corpus has no known truth (only a synthetic corpus does)")
    return corpus.root / "truth"


@lru_cache(maxsize=8)
def _generator_info(path: Path) -> dict:
    """generator.json, parsed once."""
    return json.loads(path.read_text())


def generator_info(corpus: Corpus) -> dict:
    """The profile, seed, styles and capture noise that made the corpus."""
    return _generator_info(_truth_dir(corpus) / "generator.json")


def check_version(corpus: Corpus) -> dict:
    """generator.json, refused in one line where another version of the generator made the corpus."""
    from headpose_lib.synthetic.generator import GENERATOR_VERSION
    info = generator_info(corpus)
    if info.get("generator_version") != GENERATOR_VERSION:
        raise HeadposeError(_truth_dir(corpus) / "generator.json", f"made by generator version "
                            f"{info.get('generator_version')}, this code draws version {GENERATOR_VERSION}: "
                            f"generate the corpus again (headpose corpus generate --overwrite)")
    return info


def styles(corpus: Corpus) -> dict:
    """The motion styles of actors 0 (A) and 1 (B) that made the corpus."""
    from headpose_lib.synthetic.generator import styles_from_json
    return styles_from_json(check_version(corpus)["styles"])


def session_truth(corpus: Corpus, session: str) -> dict:
    """The stored truth of one session: pose_A, pose_B (degrees), events and the script."""
    with np.load(_truth_dir(corpus) / f"{session}.npz") as z:
        return {k: z[k] for k in z.files}


def script(corpus: Corpus, session: str) -> Script:
    """The conversation script of one session."""
    return Script.from_npz(session_truth(corpus, session), prefix="script_")


def true_pose(corpus: Corpus, session: str, actor: str) -> np.ndarray:
    """The true head rotation (n_frames, 3) in degrees, before tracking noise."""
    return session_truth(corpus, session)[f"pose_{actor}"].astype(np.float64)


def alternatives(corpus: Corpus, session: str, k: int, actor: str, first: int = 0, bob_phase: int = 0) -> np.ndarray:
    """K true alternative rotations (k, n_frames, 3) in degrees of `actor` for the session's same speech.

    bob_phase 1 draws the same K with the speaking yaw bob's sides swapped (`motion.gesture_tracks`).
    """
    info = generator_info(corpus)
    sc = script(corpus, session)
    st = styles(corpus)[ACTORS.index(actor)]
    s_index = int(session.lstrip("s"))
    n_frames = corpus.session(session).n_frames
    out = np.empty((k, n_frames, 3))
    for j in range(k):
        r = rng(info["seed"], "alternative", s_index, first + j, ACTORS.index(actor))
        out[j] = motion.draw_motion(sc, ACTORS.index(actor), st, n_frames, r, bob_phase)[0]
    return out


def utterance_alternatives(corpus: Corpus, utt: Utterance, role: str, k: int) -> np.ndarray:
    """K true alternatives (k, n_frames, 3) degrees of an utterance's speaker or listener track."""
    actor = utt.speaker if role == "speaker" else utt.listener
    return alternatives(corpus, utt.session, k, actor)[:, utt.start_frame:utt.end_frame]


def failures(corpus: Corpus) -> list[dict]:
    """The deliberately failed reconstructions: utt_id, actor, kind, start_frame, end_frame, description."""
    with (_truth_dir(corpus) / "failures.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def failed_utterances(corpus: Corpus) -> set[str]:
    """Ids of utterances whose speaker or listener track overlaps an injected failure."""
    broken = {}
    for row in failures(corpus):
        sid = row["utt_id"].split("_")[0]
        broken.setdefault((sid, row["actor"]), []).append((int(row["start_frame"]), int(row["end_frame"])))
    out = set()
    for u in corpus.utterances:
        for actor in ACTORS:
            for a, b in broken.get((u.session, actor), []):
                if a < u.end_frame and b > u.start_frame:
                    out.add(u.utt_id)
    return out


def explained_variance(corpus: Corpus, k: int = 16, sessions: list[str] | None = None,
                       order: int = 0) -> dict[str, np.ndarray]:
    """Share of motion variance explained by the speech, var(E[x | speech]) / var(x), per group and axis.

    Groups are speaker_A, speaker_B, listener_A, listener_B (one actor in one role, as a single-actor model
    sees them). From k alternatives per session: the within-speech variance w is their variance around their
    mean, the total is the variance of all alternatives pooled, and the conditional mean's variance is total - w.
    With order 1 or 2 the same share is taken of delta 1 or delta 2 (x[t] - x[t-1], once or twice) instead.
    """
    if order not in (0, 1, 2):
        raise ValueError(f"order must be 0, 1 or 2, got {order}")
    from headpose_lib.corpus.stats import GROUPS
    within = {g: [] for g in GROUPS}
    pooled = {g: [] for g in GROUPS}
    for sess in corpus.sessions if sessions is None else [corpus.session(s) for s in sessions]:
        for actor in ACTORS:
            alt = alternatives(corpus, sess.session_id, k, actor)  # (k, n_frames, 3)
            for u in sess.utterances:
                group = f"{'speaker' if u.speaker == actor else 'listener'}_{actor}"
                seg = np.diff(alt[:, u.start_frame:u.end_frame], n=order, axis=1)  # (k, T - order, 3)
                within[group].append(seg.var(axis=0, ddof=1))  # (T, 3)
                pooled[group].append(seg.reshape(-1, 3))
    return {g: 1.0 - np.concatenate(within[g]).mean(0) / np.concatenate(pooled[g]).var(0) for g in GROUPS if within[g]}


def recovery_error(corpus: Corpus, prepared, session: str, actor: str) -> np.ndarray:
    """Recovered minus true rotation (n_frames, 3) degrees, after turning the reference into the template's frame.

    The recovered angles are relative to the frontal reference (the actor's average pose); with the rotation
    R_off between the template and that reference, R_true = R_recovered R_off, so the comparison is exact
    even for large angles (Euler angles do not add).
    """
    from headpose_lib.core.rotation import euler_to_matrix, matrix_to_euler
    from headpose_lib.corpus import procrustes
    from headpose_lib.synthetic import face
    ref, points = prepared.reference(actor)
    r_off, _ = procrustes.kabsch(ref[points], face.template(actor)[points])  # ref ~ template R_off^T + t
    rec = euler_to_matrix(prepared.pose(session, actor, norm=None)) @ r_off
    return matrix_to_euler(rec) - true_pose(corpus, session, actor)


def _frame_offset(prepared, actor: str) -> np.ndarray:
    """R_off with R_recovered = R_true R_off^T: the template frame seen from the prepared reference."""
    from headpose_lib.corpus import procrustes
    from headpose_lib.synthetic import face
    ref, points = prepared.reference(actor)
    return procrustes.kabsch(ref[points], face.template(actor)[points])[0]


def alternatives_by_utterance(corpus: Corpus, prepared, utterances: list[Utterance], role: str,
                              k: int, bob_phase: int = 0) -> dict[str, np.ndarray]:
    """utt_id -> K true alternatives (k, n_frames, 3), normalised, drawing each session and actor once."""
    from headpose_lib.core.rotation import euler_to_matrix, matrix_to_euler
    out, by_track = {}, {}
    for u in utterances:
        by_track.setdefault((u.session, u.speaker if role == "speaker" else u.listener), []).append(u)
    for (session, actor), utts in by_track.items():
        alt = alternatives(corpus, session, k, actor, bob_phase=bob_phase)  # (k, n_frames, 3) degrees, template frame
        rec = matrix_to_euler(euler_to_matrix(alt) @ _frame_offset(prepared, actor).T)  # as preparation sees it
        rec = (rec - prepared.mean) / prepared.std
        for u in utts:
            out[u.utt_id] = rec[:, u.start_frame:u.end_frame]
    return out


def parity_blind(corpus: Corpus, prepared, utterances: list[Utterance], role: str, k: int,
                 drawn: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """utt_id -> K draws (k, n_frames, 3) normalised, each an alternative averaged with its bob's sides swapped.

    The side the speaking yaw bob swings to alternates syllable by syllable from the start of the utterance.
    The speech settles it, so the conditional mean holds the bob; but a predictor that reads a window of the
    utterance (the paper's 129 frames) cannot count the syllables since its start, and for it the side is
    a coin toss. The mean of these draws is the conditional mean without the side: the best such a
    predictor can do. (A listener's head bobs only in its own turns, so for it the draws are all but the
    alternatives.) `drawn`: the K alternatives of
    `alternatives_by_utterance`, where they are drawn already.
    """
    a = alternatives_by_utterance(corpus, prepared, utterances, role, k) if drawn is None else drawn
    b = alternatives_by_utterance(corpus, prepared, utterances, role, k, bob_phase=1)
    return {u: 0.5 * (a[u] + b[u]) for u in a}


def error_to_mean(track: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """Summed squared error per axis (3,) of a track (T, 3) against the mean of the distribution that K draws
    (k, T, 3) sample: the error to their mean less that mean's own noise, var / K (unbiased either way)."""
    return ((draws.mean(0) - track) ** 2).sum(0) - draws.var(0, ddof=1).sum(0) / len(draws)


def prepared_alternatives(corpus: Corpus, prepared, utt: Utterance, role: str, k: int) -> np.ndarray:
    """K true alternatives (k, n_frames, 3) of an utterance's track in the prepared corpus's normalised units."""
    return alternatives_by_utterance(corpus, prepared, [utt], role, k)[utt.utt_id]


def floor_mse(tracks, alternatives) -> np.ndarray:
    """The best achievable MSE per axis (3,): recorded tracks (T, 3) against the mean of their K alternatives.

    E[track | speech] is estimated by the mean of K alternatives; the recorded track is an independent draw,
    so the raw error overstates the floor by (1 + 1/K), which is divided out.
    """
    err = sum(((t - a.mean(0)) ** 2).sum(0) for t, a in zip(tracks, alternatives))  # (3,)
    k = len(alternatives[0])
    return err / sum(len(t) for t in tracks) * k / (k + 1)


def best_mse(corpus: Corpus, prepared, utterances: list[Utterance], role: str, k: int = 16) -> np.ndarray:
    """The best achievable MSE per axis (normalised units): the recorded track against E[track | speech]."""
    alts = alternatives_by_utterance(corpus, prepared, utterances, role, k)
    return floor_mse([prepared.track(u, role) for u in utterances], [alts[u.utt_id] for u in utterances])
