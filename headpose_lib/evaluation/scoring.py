"""Every model and baseline scored the same way on the test split, against floors and ceilings (notebook 08).

A row is a predictor: predict(u, features, speaker_track) -> (S, T, 3) normalised rotation for a test
utterance u, given the speaker's features (T, 40) and the speaker's recorded track (T, 3) (which only the
copy-the-speaker baseline reads). Passing another utterance's features and speaker track is the
mismatched-partner test. Models use the setups of the paper's tables (`TABLE_SETUPS`); baselines:

- mean pose: the mean of the group's training tracks (the best constant);
- random clip: a random stretch of real motion from the group's training tracks (right dynamics, no audio);
- nearest neighbour: for each window of the test audio, the motion of the training window whose audio is
  nearest (features averaged over 4 sub-blocks), overlap-added with Hann weights;
- copy the speaker (listener only): the speaker's own recorded motion.

On the synthetic corpus the generator's K true alternatives give the ceiling row (alternative 0 scored as a
prediction, against the others), the floor of the MSE (the recorded track against their mean) and the
conditional-mean row: the mean of the K alternatives, E[motion | speech] estimated, the best predictor under
MSE. With K alternatives that estimate keeps 1/K of the variance the speech does not explain (the mean of K
independent draws around E[motion | speech]), so its MSE is (1 + 1/K) times the floor and its deltas are a
little rougher than those of the true conditional mean; K -> infinity gives the mean itself. The recorded
row holds what is measured on the recording itself: the listener's coupling to its speaker's cues. The
field's metrics (`field`: P-FD, SID, rPCC) are scored per utterance and averaged, as DualTalk and TIMAR do;
the partner they read is the other person's recorded track (the listener's for a speaker, and so on), and an
utterance whose partner is not tracked is left out of P-FD and rPCC.

The reference rows (`REFERENCE_ROWS`) use the truth and compete in no column. Delta statistics are read
against the Table 1 of the same recorded test utterances (`recorded_table1`), not the whole corpus's: a
median of per-utterance extremes depends on how many utterances there are and how long. Fréchet distances
are reported relative to the ceiling row where there is one ("FD d2 / true" = 1: as far from the recording as
another true draw), as they are without one (units^2, (units/s)^2, (units/s^2)^2). Mismatched input: each test utterance is
predicted again from the next one's audio (`mismatched`); "mismatch / MSE" is the MSE of that prediction over
the MSE with its own audio, 1 for a row that ignores its input.

A group without data (the roles of an untracked partner) has no test utterances, no trained setup and no
predictor; its rows and cells are left out.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import torch

from headpose_lib.core.conventions import FPS
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.seeding import rng
from headpose_lib.core.sizes import CI
from headpose_lib.corpus import stats
from headpose_lib.corpus.load import Utterance
from headpose_lib.evaluation import coupling, field, metrics
from headpose_lib.evaluation.recombination import paper_hop
from headpose_lib.models import blstm, cvae, prior_motion, sequence_cvae, speech_prior
from headpose_lib.models.registry import setup_utterances
from headpose_lib.models.windows import WindowConfig, predict_utterance
from headpose_lib.training import cache, parallel
from headpose_lib.training.protocol import TrainConfig
from headpose_lib.training.sequence_cvae import ensure_sequence_cvae as ensure_ours
from headpose_lib.training.speech_prior import ensure_speech_prior as ensure_prior

GROUPS = stats.GROUPS
ROLE_GROUPS = {"speaker": ("speaker_A", "speaker_B"), "listener": ("listener_A", "listener_B")}
TABLE_SETUPS = {  # which trained setup predicts each group, as in the paper's Tables 2, 3 and 4
    "BLSTM": {g: g for g in GROUPS},
    "prior motion": {"speaker_A": "speaker_A", "speaker_B": "speaker_B", "listener_A": "listener_AB", "listener_B": "listener_AB"},
    "CVAE": {"speaker_A": "speaker_AB", "speaker_B": "speaker_AB", "listener_A": "listener_AB", "listener_B": "listener_AB"},
}
TABLE_SETUPS["CVAE (ours)"] = TABLE_SETUPS["CVAE"]  # our sequence CVAE (notebook 09), in the same setups
FD = ("FD pose", "FD d1", "FD d2")
# metric -> which way is better: "low", "high", "one" (a ratio to the truth, best at 1), "truth" (nearest the
# value of its row in TRUTH_ROW) or "context" (read beside another column)
METRICS = {"MSE": "low", "MSE / floor": "low", "MSE deg2": "low", "mismatch / MSE": "truth",
           **{m: "low" for m in FD}, **{f"{m} / true": "low" for m in FD}, "H speed": "low", "H accel": "low",
           "speed deg/s": "truth", "stats |log|": "low", "best CCC": "high", "least DTW": "low", "spread / true": "one",
           "coupling": "truth", "mismatched": "context",
           "P-FD": "low", "SID": "truth", "rPCC": "low"}  # mismatched: the coupling with another utterance's input
REFERENCE_ROWS = ("true alternative", "conditional mean", "recorded")  # rows of the truth, not predictors
TRUTH_ROW = {"speed deg/s": "true alternative", "SID": "true alternative", "mismatch / MSE": "conditional mean", "coupling": "recorded"}

Predictor = Callable[[Utterance, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Sizes:
    """The notebooks' model sizes and protocol (05, 06, 07 defaults, `core.sizes.CI`), so their cached checkpoints are reused."""

    n_steps: int = CI.n_steps
    span_k: int = CI.span_k
    train_hop: int = CI.train_hop
    n_hidden: int = CI.n_hidden
    n_layers: int = CI.n_layers
    n_motion_hidden: int = CI.n_motion_hidden
    n_prior: int = CI.n_prior
    n_latent: int = CI.n_latent
    n_encoder_hidden: int = CI.n_encoder_hidden
    beta: float = CI.beta
    batch_size: int = CI.batch_size
    max_epochs: int | None = CI.max_epochs
    patience: int = CI.patience
    seed: int = CI.seed
    segment: int = CI.segment  # frames per latent of our sequence CVAE
    sequence_hop: int = CI.sequence_hop  # stride between our sequence CVAE's training windows


def _configs(sz: Sizes):
    """The protocol, windows and model configurations of the notebooks' sizes."""
    tcfg = TrainConfig(patience=sz.patience, max_epochs=sz.max_epochs, seed=sz.seed)
    w = WindowConfig(n_steps=sz.n_steps, span_k=sz.span_k, hop=sz.train_hop)
    w1 = WindowConfig(n_steps=sz.n_steps, span_k=1, hop=sz.train_hop)
    bm = blstm.BLSTMConfig(n_hidden=sz.n_hidden, n_layers=sz.n_layers, span_k=sz.span_k)
    pmc = prior_motion.PriorMotionConfig(n_hidden=sz.n_hidden, n_layers=sz.n_layers, n_motion_hidden=sz.n_motion_hidden,
                                         n_prior=sz.n_prior)
    cm = cvae.CVAEConfig(n_latent=sz.n_latent, n_hidden=sz.n_hidden, n_layers=sz.n_layers,
                         n_encoder_hidden=sz.n_encoder_hidden, span_k=sz.span_k)
    return tcfg, w, w1, bm, pmc, cm


def ensure_cvae(corpus, setup: str, sz: Sizes, progress: bool = True):
    """The paper's CVAE of a setup at the notebooks' sizes, from the checkpoint cache or trained there first."""
    tcfg, w, _, _, _, cm = _configs(sz)
    return cache.ensure_cvae(corpus, setup, w, cm, tcfg, sz.batch_size, sz.beta, progress)


def ensure_sequence_cvae(corpus, setup: str, sz: Sizes, progress: bool = True):
    """Our sequence CVAE of a setup on the combined BLSTM of the same sizes, each trained first if need be."""
    tcfg, w, _, bm, _, _ = _configs(sz)
    mean = cache.ensure_blstm(corpus, setup, w, bm, tcfg, sz.batch_size, progress)
    return ensure_ours(corpus, setup, replace(w, hop=sz.sequence_hop), sequence_config(sz), tcfg, sz.batch_size,
                       sz.beta, mean, progress)


def ensure_speech_prior(corpus, setup: str, sz: Sizes, progress: bool = True):
    """Our CVAE of a setup with its speech prior: the sequence CVAE (trained first if need be), then the prior on its codes."""
    tcfg = _configs(sz)[0]
    return ensure_prior(corpus, setup, ensure_sequence_cvae(corpus, setup, sz, progress), sz.n_hidden, tcfg,
                        sz.batch_size, progress)


def ensure_models(corpus, sz: Sizes) -> dict[str, dict]:
    """The trained models of each family by setup, with their window configurations.

    Each family trains in worker processes on one thread each, two at a time on two cores, as notebooks 05-09
    train them (`training/parallel.py`): first the BLSTMs, with the combined ones our CVAE's mean paths use,
    the prior-motion models and the paper's CVAE, then our CVAE on those mean paths. "CVAE (ours)" is our
    sequence CVAE with its speech prior (`models/speech_prior.py`), fitted in the same worker.
    """
    tcfg, w, w1, bm, pmc, cm = _configs(sz)
    out = {"BLSTM": {}, "prior motion": {}, "CVAE": {}, "CVAE (ours)": {}, "window": w}
    means = sorted(set(TABLE_SETUPS["CVAE (ours)"].values()))
    calls = {"BLSTM": (cache.ensure_blstm, [*TABLE_SETUPS["BLSTM"].values(), *means], w, bm, tcfg, sz.batch_size),
             "prior motion": (cache.ensure_prior_motion, sorted(set(TABLE_SETUPS["prior motion"].values())), w1, pmc,
                              tcfg, sz.batch_size),
             "CVAE": (ensure_cvae, sorted(set(TABLE_SETUPS["CVAE"].values())), sz),
             "CVAE (ours)": (ensure_speech_prior, means, sz)}  # after the BLSTMs: they are its mean paths
    jobs = {f: parallel.setup_jobs(ensure, corpus, *rest) for f, (ensure, *rest) in calls.items()}
    parallel.ensure_all(jobs["BLSTM"] + jobs["prior motion"] + jobs["CVAE"], then=jobs["CVAE (ours)"])
    for family, (ensure, setups, *args) in calls.items():
        models, _, problems = parallel.load_setups(ensure, corpus, setups, *args)
        for s in sorted(set(TABLE_SETUPS[family].values())):
            if s in models:
                out[family][s] = models[s]
            else:  # a setup without data is left out
                print(f"{family} {s}: {problems[s]}")
    return out


def sequence_config(sz: Sizes) -> sequence_cvae.SequenceCVAEConfig:
    """Our sequence CVAE at the notebooks' sizes, its mean path the combined BLSTM of the same sizes."""
    return sequence_cvae.SequenceCVAEConfig(n_latent=sz.n_latent, segment=sz.segment, n_hidden=sz.n_hidden,
                                            n_layers=sz.n_layers, n_encoder_hidden=sz.n_encoder_hidden,
                                            span_k=sz.span_k, mean_hidden=sz.n_hidden, mean_layers=sz.n_layers)


def group_of(u: Utterance, role: str) -> str:
    """speaker_A ... listener_B: the role and the actor whose head it is."""
    return f"{role}_{u.speaker if role == 'speaker' else u.listener}"


def utterance_seed(seed: int, u: Utterance) -> int:
    """A seed of its own for each utterance, reproducible from the run's seed and the utterance id."""
    return seed * 1000003 + zlib.crc32(u.utt_id.encode())


def fit_length(x: np.ndarray, n: int) -> np.ndarray:
    """x (T, ...) cut or tiled along time to n frames (for driving a model with another utterance's audio)."""
    return np.resize(x, (n, *x.shape[1:])) if len(x) != n else x


def draw_clip(tracks: list[np.ndarray], n: int, r: np.random.Generator) -> np.ndarray:
    """n frames (n, d) of real motion: a random stretch of a track that long, else tracks joined where they match."""
    # every stretch of n frames of every track is equally likely. Where no track holds n frames, tracks are
    # joined, never tiled (`fit_length` jumps at every seam): the clip goes on from the frame whose pose and
    # velocity (each standardised over all frames) are nearest to those where it stops, leaving at least half
    # the longest track (or all that is needed), and that continuation is shifted to start from where the clip
    # stops, the shift fading out linearly over it: the seam's step is the continuation's own, real, step
    if not tracks or not isinstance(n, (int, np.integer)) or n < 1:
        raise HeadposeError(None, f"draw_clip needs at least one track and n >= 1 frames, got {len(tracks)} tracks, n={n!r}")
    room = np.array([len(t) - n + 1 for t in tracks])  # (N,) stretches of n frames in each track
    if room.max() > 0:
        i = r.choice(len(tracks), p=np.maximum(room, 0) / np.maximum(room, 0).sum())
        start = r.integers(room[i])
        return tracks[i][start:start + n]
    usable = [np.asarray(t, dtype=float) for t in tracks if len(t) >= 3]  # a pose, a velocity and a next frame
    if not usable:
        raise HeadposeError(None, f"cannot join tracks of {max(len(t) for t in tracks)} frames or fewer into {n} frames")
    state = [np.concatenate([t[1:-1], np.diff(t, axis=0)[:-1]], 1) for t in usable]  # (T_i - 2, 2d): x[f], x[f] - x[f-1]
    sd = np.concatenate(state).std(0)  # (2d,)
    sd = np.where(sd > 0, sd, 1.0)
    longest = max(len(t) for t in usable)
    clip = usable[r.integers(len(usable))]  # (T, d), growing to n frames
    while len(clip) < n:
        need = n - len(clip)
        end = np.concatenate([clip[-1], clip[-1] - clip[-2]]) / sd  # (2d,) where the clip stops
        best = (np.inf, None, 0)
        for t, st in zip(usable, state):
            ok = len(t) - 2 - np.arange(len(st)) >= min(need, longest // 2)  # (T_i - 2,) frames left after state f
            d = np.where(ok, ((st / sd - end) ** 2).sum(1), np.inf)  # (T_i - 2,)
            f = int(np.argmin(d))
            if d[f] < best[0]:
                best = (d[f], t, f + 1)  # state f is frame f + 1 of the track
        _, t, f = best
        nxt = t[f + 1:f + 1 + need]  # (m, d): what follows the matched frame
        fade = 1 - np.arange(len(nxt))[:, None] / len(nxt)  # (m, 1), 1 at the seam down to 1/m
        clip = np.concatenate([clip, nxt + fade * (clip[-1] - t[f])])  # nxt[0] - clip[-1] = t[f + 1] - t[f]
    return clip[:n]  # (n, d)


# ---------------------------------------------------------------- predictors

def model_predictor(family: str, models: dict, prepared, n_samples: int = 1, seed: int = 0,
                    hop: int | None = None) -> Callable[[str], Predictor]:
    """group -> predictor of one model family, in the setups of the paper's tables (hop: `recombination`)."""
    w = models["window"]
    hop = paper_hop(w) if hop is None else hop  # the paper's recombination unless told otherwise
    removed = prior_motion.removed_frames(prepared)

    def for_group(group: str) -> Predictor | None:
        if TABLE_SETUPS[family][group] not in models[family]:
            return None  # its setup had no data
        model, role = models[family][TABLE_SETUPS[family][group]], group.split("_")[0]

        def predict(u, features, speaker_track):
            if family == "BLSTM":
                return predict_utterance(model, features, w, hop)[0][None]  # (1, T, 3)
            if family == "prior motion":
                s = prior_motion.start_motion(prepared, u, role, model.config.n_prior, removed)
                return prior_motion.rollout(model, features, s, w.n_steps)[0][None]  # (1, T, 3)
            return draw_samples(model, features, w, n_samples, utterance_seed(seed, u), hop)  # (S, T, 3)
        return predict
    return for_group


def draw_samples(model, features: np.ndarray, w: WindowConfig, n_samples: int, seed: int, hop: int) -> np.ndarray:
    """Samples (S, T, 3) of one utterance from any of the CVAEs: the paper's, our sequence CVAE, or it with its speech prior."""
    sampler = {cvae.CVAE: cvae, sequence_cvae.SequenceCVAE: sequence_cvae, speech_prior.SpeechPriorCVAE: speech_prior}
    return sampler[type(model)].sample_utterance(model, features, w, n_samples, seed, hop=hop)[0]


def mean_pose_predictor(prepared, train: list[Utterance]) -> Callable[[str], Predictor]:
    """group -> the mean of the group's training tracks, at every frame."""
    def for_group(group):
        role = group.split("_")[0]
        tracks = [prepared.track(v, role) for v in setup_utterances(train, group) if prepared.usable(v, role)]
        if not tracks:
            return None
        mean = np.concatenate(tracks).mean(0)  # (3,)
        return lambda u, features, speaker_track: np.broadcast_to(mean, (1, len(features), 3)).copy()
    return for_group


def random_clip_predictor(prepared, train: list[Utterance], seed: int = 0) -> Callable[[str], Predictor]:
    """group -> a random stretch of the group's training motion as long as the utterance (`draw_clip`)."""
    def for_group(group):
        role = group.split("_")[0]
        tracks = [prepared.track(v, role) for v in setup_utterances(train, group) if prepared.usable(v, role)]
        if not tracks:
            return None

        def predict(u, features, speaker_track):
            return draw_clip(tracks, len(features), rng(utterance_seed(seed, u), "random clip"))[None]  # (1, T, 3)
        return predict
    return for_group


def _descriptors(features: np.ndarray, starts: np.ndarray, win: int) -> np.ndarray:
    """Audio of each window (W, 4 * 40): its features averaged over 4 equal sub-blocks."""
    f = np.concatenate([features, np.zeros((max(win - len(features), 0), features.shape[1]), features.dtype)])
    w = f[starts[:, None] + np.arange(win)]  # (W, win, 40)
    return w.reshape(len(starts), 4, win // 4, -1).mean(2).reshape(len(starts), -1)  # (W, 160)


def nearest_neighbour_predictor(prepared, store, train: list[Utterance], win: int = 32) -> Callable[[str], Predictor]:
    """group -> the training motion whose audio is nearest, window by window, overlap-added."""
    win -= win % 4  # whole sub-blocks

    def starts_of(T: int) -> np.ndarray:
        """Window starts every win/2 frames, the last aligned to the end (one padded window if T < win)."""
        last = max(T - win, 0)
        return np.unique(np.append(np.arange(0, last + 1, win // 2), last))

    def for_group(group):
        role = group.split("_")[0]
        descs, motions = [], []
        for v in setup_utterances(train, group):
            if v.n_frames < win or not prepared.usable(v, role):
                continue
            starts = starts_of(v.n_frames)
            descs.append(_descriptors(store.utterance(v), starts, win))
            motions.append(prepared.track(v, role)[starts[:, None] + np.arange(win)])  # (W, win, 3)
        if not descs:
            return None
        descs, motions = np.concatenate(descs), np.concatenate(motions)  # (N, 160), (N, win, 3)
        norms = (descs ** 2).sum(1)  # (N,) for |d - e|^2 = |d|^2 - 2 d.e + |e|^2
        hann = np.hanning(win + 2)[1:-1][:, None]  # (win, 1) overlap-add weights, never 0

        def predict(u, features, speaker_track):
            T = len(features)
            starts = starts_of(T)
            d = _descriptors(features, starts, win)  # (W, 160)
            best = np.argmin(norms[None] - 2 * d @ descs.T, 1)  # (W,) nearest training window (|d|^2 is the same for all)
            acc, wsum = np.zeros((max(T, win), 3)), np.zeros((max(T, win), 1))
            for s, b in zip(starts, best):
                acc[s:s + win] += hann * motions[b]
                wsum[s:s + win] += hann
            return (acc / wsum)[:T][None].astype(np.float32)  # (1, T, 3)
        return predict
    return for_group


def copy_speaker_predictor() -> Callable[[str], Predictor | None]:
    """group -> for a listener, the speaker's own recorded motion (None where it is not kept); none for a speaker."""
    return lambda group: (lambda u, f, sp: None if sp is None else sp[None]) if group.startswith("listener") else None


# ---------------------------------------------------------------- the test set and the scores

@dataclass
class TestSet:
    """Test utterances by group with what every row is scored against."""

    utts: dict[str, list[Utterance]]
    true: dict[str, list[np.ndarray]]           # recorded (T, 3) normalised
    speaker: dict[str, list[np.ndarray | None]]  # the speaker's recorded track of the same utterance, None if not kept
    features: dict[str, np.ndarray]             # utt_id -> speaker's features (T, 40)
    alternatives: dict[str, list[np.ndarray]] | None  # generator's (K, T, 3) normalised, synthetic corpora only
    std_deg: np.ndarray                         # (3,) degrees per normalised unit
    partner: dict[str, list[np.ndarray | None]] | None = None  # the other person's recorded track, None if not kept


def served(prepared, utterances: list[Utterance]) -> dict[str, list[Utterance]]:
    """group -> the utterances whose track of the group's role is kept, the ones each group is scored on."""
    return {g: [u for u in setup_utterances(utterances, g) if prepared.usable(u, g.split("_")[0])] for g in GROUPS}


def recorded_tracks(prepared, utterances: list[Utterance]) -> dict[str, list[np.ndarray]]:
    """group -> the recorded tracks (T, 3) of its `served` utterances: stats.table1 of them is their Table 1."""
    return {g: [prepared.track(u, g.split("_")[0]) for u in us] for g, us in served(prepared, utterances).items()}


def build_test_set(corpus, prepared, store, test: list[Utterance], k: int) -> TestSet:
    """The test split's tracks, features and (on a synthetic corpus) K true alternatives per utterance and role."""
    from headpose_lib.synthetic import truth
    utts = served(prepared, test)
    alts = None
    if corpus.synthetic:
        alts = {}
        for role, groups in ROLE_GROUPS.items():
            by_id = truth.alternatives_by_utterance(corpus, prepared, [u for g in groups for u in utts[g]], role, k)
            alts.update({g: [by_id[u.utt_id] for u in utts[g]] for g in groups})
    def track(u, role):
        return prepared.track(u, role) if prepared.usable(u, role) else None
    return TestSet(utts, recorded_tracks(prepared, test), {g: [track(u, "speaker") for u in us] for g, us in utts.items()},
                   {u.utt_id: store.utterance(u) for u in test}, alts, np.asarray(prepared.std),
                   {g: [track(u, "listener" if g.startswith("speaker") else "speaker") for u in us] for g, us in utts.items()})


def run_predictor(for_group, test: TestSet, groups) -> dict[str, list[np.ndarray]]:
    """Predictions (S, T, 3) for every test utterance of the groups the predictor serves (and that have data)."""
    out = {}
    torch.manual_seed(0)
    for g in groups:
        p = for_group(g) if test.utts[g] else None
        if p is not None:
            preds = [p(u, test.features[u.utt_id], sp) for u, sp in zip(test.utts[g], test.speaker[g])]
            if all(x is not None for x in preds):
                out[g] = preds
    return out


def _partner(i: int, n: int) -> int:
    """The utterance whose input drives utterance i in the mismatched test: the next one of its group."""
    return (i + 1) % n


def mismatched(for_group, test: TestSet, group: str) -> list[np.ndarray]:
    """Predictions for each utterance driven by the next utterance's audio (and speaker), fitted to its length."""
    p, us = for_group(group), test.utts[group]
    if len(us) < 2:
        raise HeadposeError(None, f"the mismatched test needs 2 or more test utterances of {group}, got {len(us)}")
    out = []
    for i, u in enumerate(us):
        j = _partner(i, len(us))
        sp = test.speaker[group][j]
        out.append(p(u, fit_length(test.features[us[j].utt_id], u.n_frames), None if sp is None else fit_length(sp, u.n_frames)))
    return out


def mismatched_truth(preds: dict[str, list[np.ndarray]], test: TestSet) -> dict[str, list[np.ndarray]]:
    """A reference row's mismatched predictions: each utterance gets the next one's (1, T_j, 3), fitted to its length."""
    return {g: [fit_length(ps[_partner(i, len(ps))][0], u.n_frames)[None] for i, u in enumerate(test.utts[g])]
            for g, ps in preds.items() if len(ps) >= 2}


def ceiling_predictions(test: TestSet, groups) -> dict[str, list[np.ndarray]]:
    """The generator's alternative 0 of every utterance, as if it were a prediction (1, T, 3)."""
    return {g: [a[:1] for a in test.alternatives[g]] for g in groups if test.utts[g]}


def conditional_mean_predictions(test: TestSet, groups) -> dict[str, list[np.ndarray]]:
    """E[motion | speech] of every utterance, estimated by the mean of its K true alternatives (1, T, 3)."""
    # the mean of K draws keeps 1/K of the unexplained (within-speech) variance (module docstring); its best
    # CCC and least DTW are taken against K - 1 of the alternatives it averages, a small advantage of 1/K each
    return {g: [a.mean(0, keepdims=True) for a in test.alternatives[g]] for g in groups if test.utts[g]}


def recorded_table1(test: TestSet, groups=GROUPS) -> dict:
    """Table 1 of the recorded test utterances themselves: the reference of the Tables 2-4 ratios."""
    return stats.table1({g: test.true[g] for g in groups})


def reference_tables(test: TestSet) -> dict[str, dict]:
    """Table 1 of the recorded test utterances and, with the truth, of the true alternative and the conditional mean."""
    out = {"recorded": recorded_table1(test)}
    if test.alternatives is not None:
        for name, preds in (("true alternative", ceiling_predictions(test, GROUPS)),
                            ("conditional mean", conditional_mean_predictions(test, GROUPS))):
            out[name] = stats.table1({g: [p[0] for p in preds.get(g, [])] for g in GROUPS})
    return out


def mse_floor(test: TestSet, groups) -> float | None:
    """The best achievable MSE over the groups (`truth.floor_mse`, mean of the axes); None without the truth."""
    if test.alternatives is None:
        return None
    from headpose_lib.synthetic.truth import floor_mse
    return float(floor_mse([t for g in groups for t in test.true[g]], [a for g in groups for a in test.alternatives[g]]).mean())


def _pooled_mse(preds: dict[str, list[np.ndarray]], test: TestSet, groups) -> float:
    """MSE of sample 0 against the recording over every frame of the groups' test utterances."""
    return float(np.mean(np.concatenate([(p[0] - t) ** 2 for g in groups for p, t in zip(preds[g], test.true[g])])))


def _per_utterance(memo: dict | None, kind: str, track: np.ndarray, u: Utterance, f):
    """f() of one utterance's track, kept in memo by (kind, the track array's identity, utterance)."""
    # the bootstrap of the summary scores the same arrays again in other mixes of utterances: memo keeps each
    # utterance's figure, which only depends on its arrays; its arrays stay alive as long as memo is used
    if memo is None:
        return f()
    key = (kind, id(track), u.utt_id)
    if key not in memo:
        memo[key] = f()
    return memo[key]


def _table1(preds: dict[str, list[np.ndarray]], test: TestSet, memo: dict | None) -> dict:
    """Table 1 of sample 0 of each prediction (S, T, 3) or of each track (T, 3), by group."""
    def per(g):
        return np.stack([_per_utterance(memo, "stats", p, u, lambda p=p: stats.utterance_stats(p[0] if p.ndim == 3 else p))
                         for p, u in zip(preds[g], test.utts[g])]) if preds[g] else stats.stats_table([])
    return stats.table_from_stats({g: per(g) for g in preds})


def _coupling(nods: dict[str, list[np.ndarray]], test: TestSet, groups, memo: dict | None) -> float:
    """`coupling.mean_coupling` of the nods (x of sample 0, or of a track) of the groups' utterances."""
    per = [_per_utterance(memo, "coupling", p, u, lambda p=p, u=u: coupling.mean_coupling(
        [(p[0] if p.ndim == 3 else p)[:, 0]], [test.features[u.utt_id]])) for g in groups for p, u in zip(nods[g], test.utts[g])]
    per = [c for c in per if not np.isnan(c)]  # utterances without a cue, as mean_coupling leaves them out
    return float(np.mean(per)) if per else float("nan")


def _field(preds: dict[str, list[np.ndarray]], test: TestSet, memo: dict | None) -> dict:
    """The field's P-FD, SID and rPCC (`field`) of sample 0, each utterance on its own and then averaged, as
    DualTalk and TIMAR score their clips; P-FD and rPCC only over utterances whose partner is tracked."""
    def partners(g):
        return test.partner[g] if test.partner is not None else [None] * len(test.utts[g])

    def per(kind, f):
        vals = [_per_utterance(memo, kind, p, u, lambda p=p, t=t, q=q: f(p[0], t, q))
                for g in preds for p, t, q, u in zip(preds[g], test.true[g], partners(g), test.utts[g])
                if q is not None or kind == "SID"]
        return float(np.mean(vals)) if vals else None

    out = {"P-FD": per("P-FD", field.p_fd), "SID": per("SID", lambda p, t, q: field.sid(p, t)),
           "rPCC": per("rPCC", lambda p, t, q: float(field.rpcc(p, t, q).mean()))}
    return {k: v for k, v in out.items() if v is not None}


def score(preds: dict[str, list[np.ndarray]], test: TestSet, floor: float | None, corpus_table: dict | None = None,
          mismatched_preds: dict[str, list[np.ndarray]] | None = None, dtw_step: int = 3, band: float = 20,
          memo: dict | None = None) -> dict:
    """The metric columns of one row over the groups it has predictions for (normalised units unless named)."""
    # corpus_table: the Table 1 "stats |log|" reads the delta statistics against, by default that of the same
    # recorded test utterances (`recorded_table1`); mismatched_preds: the same row driven by other utterances' input;
    # memo: a dict kept across calls on the same arrays (`_per_utterance`), for the bootstrap
    gs = list(preds)
    first = [p[0] for g in gs for p in preds[g]]  # sample 0 of every utterance, (T, 3) each
    true = [t for g in gs for t in test.true[g]]
    row = {"MSE": _pooled_mse(preds, test, gs)}
    row["MSE / floor"] = row["MSE"] / floor if floor else np.nan
    row["MSE deg2"] = float(np.mean(np.concatenate([(p - t) ** 2 for p, t in zip(first, true)]).mean(0) * test.std_deg ** 2))
    mm = [g for g in gs if mismatched_preds is not None and g in mismatched_preds]
    if mm:  # does the right input help? 1 for a row that ignores it
        row["mismatch / MSE"] = _pooled_mse(mismatched_preds, test, mm) / _pooled_mse(preds, test, mm)
    fd = metrics.frechet_suite(first, true, FPS)
    row.update({"FD pose": fd["pose"], "FD d1": fd["delta1"], "FD d2": fd["delta2"]})
    h = metrics.motion_hellinger(first, true, FPS)
    row.update({"H speed": h["speed"], "H accel": h["acceleration"]})
    row["speed deg/s"] = float(np.mean([np.linalg.norm(metrics.velocity(p * test.std_deg), axis=1).mean() for p in first]))
    reference = _table1({g: test.true[g] for g in gs}, test, memo) if corpus_table is None else corpus_table
    ours = _table1(preds, test, memo)
    ratio = np.array([[np.array(ours[g][d]) / np.array(reference[g][d]) for d in ("delta1", "delta2")] for g in gs])
    with np.errstate(divide="ignore"):
        row["stats |log|"] = float(np.abs(np.log(ratio)).mean())  # inf for a still prediction (no deltas at all)
    if test.alternatives is not None:
        sets = [a for g in gs for a in test.alternatives[g]]
        best = [metrics.best_of_set(p[::dtw_step], a[1:, ::dtw_step], band) for p, a in zip(first, sets)]
        row["best CCC"] = float(np.nanmean([b["ccc"] for b in best]))
        row["least DTW"] = float(np.mean([b["dtw"] / (len(p) / dtw_step) for b, p in zip(best, first)]))  # per frame
        spreads = [(metrics.pairwise_distance(p) if len(p) > 1 else 0.0) / metrics.pairwise_distance(a[1:])
                   for g in gs for p, a in zip(preds[g], test.alternatives[g])]
        row["spread / true"] = float(np.mean(spreads))
    row.update(_field(preds, test, memo))
    listeners = [g for g in gs if g.startswith("listener")]
    if listeners:  # the nod (x) against the speaker's cues (coupling.pause_falls), read beside the recorded listener's
        row["coupling"] = _coupling(preds, test, listeners, memo)
        if all(g in mm for g in listeners):
            row["mismatched"] = _coupling(mismatched_preds, test, listeners, memo)
    return row


def format_summary(rows: dict[str, dict], title: str = "") -> str:
    """A text table: rows the models and baselines, columns the metrics, with which way is better."""
    cols = [m for m in METRICS if any(m in r for r in rows.values())]
    arrow = {"low": "(lower)", "high": "(higher)", "one": "(near 1)", "truth": "(as true)", "context": "(vs coupling)"}
    lines = [title] if title else []
    lines.append(f"{'':<18}" + "".join(f"{c:>15}" for c in cols))
    lines.append(f"{'':<18}" + "".join(f"{arrow[METRICS[c]]:>15}" for c in cols))
    for name, r in rows.items():
        lines.append(f"{name:<18}" + "".join(f"{r[c]:15.3f}" if c in r and not np.isnan(r[c]) else f"{'-':>15}" for c in cols))
    return "\n".join(lines)


def winners(rows: dict[str, dict], exclude=REFERENCE_ROWS) -> dict[str, str]:
    """metric -> the best row by the metric's direction, the reference rows excluded; "as true": nearest its TRUTH_ROW."""
    out = {}
    for m, way in METRICS.items():
        cand = {k: r[m] for k, r in rows.items() if k not in exclude and m in r and np.isfinite(r[m])}
        if not cand or way == "context":
            continue
        if way == "truth":
            ref = rows.get(TRUTH_ROW[m], {}).get(m)
            if ref is None or not np.isfinite(ref) or ref <= 0:
                continue
            out[m] = min(cand, key=lambda k: abs(np.log(cand[k] / ref)) if cand[k] > 0 else np.inf)
        elif way == "one":
            out[m] = min(cand, key=lambda k: abs(np.log(cand[k])) if cand[k] > 0 else np.inf)
        else:
            out[m] = (min if way == "low" else max)(cand, key=cand.get)
    return out


def relative_fd(rows: dict[str, dict], ceiling: str = "true alternative") -> dict[str, dict]:
    """The rows with each Fréchet distance as a multiple of the ceiling row's ("FD d2 / true"); as they are without it."""
    if ceiling not in rows:
        return rows
    ref = rows[ceiling]
    return {name: {(f"{k} / true" if k in FD else k): (v / ref[k] if k in FD else v) for k, v in r.items()}
            for name, r in rows.items()}


def predictors(models: dict, prepared, store, train: list[Utterance], n_samples: int, seed: int = 0,
               hop: int | None = None) -> dict:
    """Every row's predictor (group -> predictor): the models (windows `hop` apart, default the paper's), then the baselines."""
    return {"BLSTM": model_predictor("BLSTM", models, prepared, hop=hop),
            "prior motion": model_predictor("prior motion", models, prepared),
            "CVAE": model_predictor("CVAE", models, prepared, n_samples, seed, hop),
            "CVAE (ours)": model_predictor("CVAE (ours)", models, prepared, n_samples, seed, hop),
            "mean pose": mean_pose_predictor(prepared, train), "random clip": random_clip_predictor(prepared, train, seed),
            "nearest neighbour": nearest_neighbour_predictor(prepared, store, train), "copy speaker": copy_speaker_predictor()}


def role_predictions(rows_from: dict, test: TestSet, groups) -> tuple[dict, dict]:
    """name -> group -> predictions of every row of one role (the reference rows too), and of the same rows on mismatched input."""
    preds, mm = {}, {}
    for name, for_group in rows_from.items():
        p = run_predictor(for_group, test, groups)
        if p:
            preds[name] = p
            mm[name] = {g: mismatched(for_group, test, g) for g in p if len(test.utts[g]) >= 2}
    if test.alternatives is not None and any(test.utts[g] for g in groups):
        for name, make in (("true alternative", ceiling_predictions), ("conditional mean", conditional_mean_predictions)):
            preds[name] = make(test, groups)
            mm[name] = mismatched_truth(preds[name], test)
    return preds, mm


def score_rows(preds: dict, mm: dict, test: TestSet, floor: float | None, groups, corpus_table: dict | None = None,
               memo: dict | None = None) -> dict:
    """row -> metric for one role's predictions (`role_predictions`), the recorded listener's coupling beside them."""
    rows = {name: score(p, test, floor, corpus_table, mm.get(name), memo=memo) for name, p in preds.items()}
    if "true alternative" in rows:
        rows["true alternative"].pop("spread / true", None)  # one draw against the others: not a diversity measure
    listeners = [g for g in groups if g.startswith("listener") and test.utts[g]]
    if listeners:  # the recorded listener's own coupling to its speaker's cues: what "as true" means
        rows["recorded"] = {"coupling": _coupling(test.true, test, listeners, memo)}
    return relative_fd(rows)


def evaluate(rows_from: dict, test: TestSet, corpus_table: dict | None = None) -> dict[str, dict[str, dict]]:
    """role -> row -> metric: every predictor on its own and on mismatched input, then the reference rows."""
    # corpus_table: as in `score`, by default the Table 1 of the recorded test utterances of each role
    out = {}
    for role, groups in ROLE_GROUPS.items():
        preds, mm = role_predictions(rows_from, test, groups)
        out[role] = score_rows(preds, mm, test, mse_floor(test, groups), groups, corpus_table)
    return out
