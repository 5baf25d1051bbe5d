"""The numbers of results/paper/: each shipped model on the test split, and notebook 08's summary with intervals.

All on the held-out test utterances, in normalised units unless a name says degrees. Intervals are 95%
bootstrap intervals over the test utterances (resampled with replacement within each group). The floor is
the MSE of the generator's conditional mean E[motion | speech], estimated from K true alternatives
(`truth.floor_mse`); the conditional mean's own delta statistics are those of the mean of the K
alternatives, which keeps 1/K of the unexplained variance.
"""

from __future__ import annotations

import numpy as np
import torch

from headpose_lib.corpus import stats
from headpose_lib.corpus.load import load_corpus
from headpose_lib.evaluation.recombination import paper_hop
from headpose_lib.evaluation import metrics, sampling, scoring
from headpose_lib.models import causal, prior_motion
from headpose_lib.models.registry import SETUPS, setup_utterances
from headpose_lib.models.windows import WindowConfig, predict_utterance, window_starts
from headpose_lib.synthetic import truth
from headpose_lib.training.cache import load_model

_ALTS: dict = {}  # (corpus, group, k) -> alternatives per test utterance, drawn once per process
SAMPLERS = ("cvae", "sequence_cvae", "speech_prior")  # the families that give samples


def groups_of(setup: str) -> list[str]:
    """The table groups a setup's model predicts."""
    role, actors = SETUPS[setup]
    return [f"{role}_{a}" for a in actors]


def windows_per_epoch(prepared, split, family: str, setup: str, cfg) -> int:
    """Training windows per epoch of a model (the paper's 7e4-3e5 range is the target)."""
    one = family == "prior_motion" or family.startswith("causal")
    w = WindowConfig(n_steps=cfg.n_steps, span_k=1 if one else cfg.span_k, hop=cfg.train_hop)
    extra = int(family[len("causal_L"):]) if family.startswith("causal_L") else 0  # a causal model reads L frames more
    return int(sum(len(window_starts(u.n_frames + extra, w)) for u in setup_utterances(split.of("train"), setup)
                   if prepared.usable(u, SETUPS[setup][0])))


def alternatives(corpus, prepared, test, group: str, k: int) -> list[np.ndarray]:
    """The generator's K alternatives (k, T, 3) of each test utterance of a group."""
    key = (str(corpus.root), group, k)
    if key not in _ALTS:
        role = group.split("_")[0]
        by_id = truth.alternatives_by_utterance(corpus, prepared, test, role, k)
        _ALTS[key] = [by_id[u.utt_id] for u in test]
    return _ALTS[key]


def parity_blind(corpus, prepared, test, group: str, k: int) -> list[np.ndarray]:
    """`truth.parity_blind` draws (k, T, 3) of each test utterance of a speaker group (the yaw bob's side averaged out)."""
    key = (str(corpus.root), group, k, "parity blind")
    if key not in _ALTS:
        drawn = dict(zip([u.utt_id for u in test], alternatives(corpus, prepared, test, group, k)))
        by_id = truth.parity_blind(corpus, prepared, test, group.split("_")[0], k, drawn)
        _ALTS[key] = [by_id[u.utt_id] for u in test]
    return _ALTS[key]


def predict(family: str, model, ckpt: dict, prepared, u, features: np.ndarray, n_samples: int, seed: int,
            removed) -> np.ndarray:
    """Predictions (S, T, 3) of one test utterance: S = 1 but for the CVAEs' samples."""
    w = WindowConfig(**ckpt["extra"]["window"])
    if family == "blstm":
        return predict_utterance(model, features, w, paper_hop(w))[0][None]  # the paper's recombination
    if family.startswith("causal"):
        return causal.predict_utterance(model, features)[None]  # read once in order, as `headpose live` streams it
    if family == "prior_motion":
        s = prior_motion.start_motion(prepared, u, ckpt["extra"]["role"], model.config.n_prior, removed)
        return prior_motion.rollout(model, features, s, w.n_steps)[0][None]
    return scoring.draw_samples(model, features, w, n_samples, scoring.utterance_seed(seed, u), paper_hop(w))


def score_model(root, prepared, store, split, family: str, setup: str, path, cfg) -> dict:
    """One shipped model on its groups' test utterances: MSE against the mean pose and the floor, its Table."""
    corpus = load_corpus(root)
    model, ckpt = load_model(path)
    torch.manual_seed(0)
    role = SETUPS[setup][0]
    removed = prior_motion.removed_frames(prepared)
    train = split.of("train")
    out = {"groups": {}}
    sq = {"model": [], "mean pose": [], "floor": [], "mean of samples": [], "blind floor": []}
    parts = {p: {"model": [], "floor": [], "blind floor": []} for p in ("first window", "after it")}  # error per part
    frames, ids = [], []
    for g in groups_of(setup):
        test = [u for u in setup_utterances(split.of("test"), g) if prepared.usable(u, role)]
        if not test:
            out["groups"][g] = {"n_test": 0, "note": "no test utterances"}
            continue
        mean = np.concatenate([prepared.track(v, role) for v in setup_utterances(train, g)
                               if prepared.usable(v, role)]).mean(0)  # (3,)
        true = [prepared.track(u, role) for u in test]
        preds = [predict(family, model, ckpt, prepared, u, store.utterance(u), cfg.n_samples, cfg.seed, removed)
                 for u in test]
        alts = alternatives(corpus, prepared, test, g, cfg.n_alternatives) if corpus.synthetic else None
        blind = parity_blind(corpus, prepared, test, g, cfg.n_alternatives) if alts and role == "speaker" else None
        k = cfg.n_alternatives
        first = len(frames)
        for p, t, u, i in zip(preds, true, test, range(len(test))):
            err = (p[0] - t) ** 2  # (T, 3)
            sq["model"].append(err.sum())
            if len(p) > 1:  # a CVAE's samples: their mean is its prediction under MSE
                sq["mean of samples"].append(((p.mean(0) - t) ** 2).sum())
            sq["mean pose"].append(((mean - t) ** 2).sum())
            if alts is not None:
                err_cm = (alts[i].mean(0) - t) ** 2  # (T, 3): the conditional mean's, estimated from K
                sq["floor"].append(err_cm.sum() * k / (k + 1))
                for part, rows in zip(parts, (slice(0, cfg.n_steps), slice(cfg.n_steps, None))):
                    parts[part]["model"].append(err[rows].sum())
                    parts[part]["floor"].append(err_cm[rows].sum() * k / (k + 1))
            if blind is not None:  # the recorded track is no draw of these (k / (k + 1) would not hold)
                sq["blind floor"].append(truth.error_to_mean(t, blind[i]).sum())
                for part, rows in zip(parts, (slice(0, cfg.n_steps), slice(cfg.n_steps, None))):
                    parts[part]["blind floor"].append(truth.error_to_mean(t[rows], blind[i][:, rows]).sum()
                                                      if len(t[rows]) else 0.0)
            frames.append(t.size)
            ids.append(u.utt_id)
        n_g = sum(frames[first:])
        out["groups"][g] = {"n_test": len(test), "table": stats.table1({g: [p[0] for p in preds]})[g],
                            "mse": float(sum(sq["model"][first:]) / n_g),
                            "mean_pose_mse": float(sum(sq["mean pose"][first:]) / n_g),
                            "floor_mse": float(sum(sq["floor"][first:]) / n_g) if alts is not None else None,
                            "floor_blind_to_bob_side_mse": float(sum(sq["blind floor"][first:]) / n_g)
                            if blind is not None else None,
                            "speed_deg_s": float(np.mean([np.linalg.norm(metrics.velocity(p[0] * prepared.std), axis=1).mean()
                                                          for p in preds]))}
        if family in SAMPLERS:  # the Table of sample j of every utterance, j = 0 .. S - 1 (the replicates of the cell test)
            out["groups"][g]["replicate_tables"] = replicate_tables(g, preds)
        if family in SAMPLERS and alts is not None:
            out["groups"][g]["spread_over_true"] = float(np.mean([metrics.pairwise_distance(p) / metrics.pairwise_distance(a)
                                                                  for p, a in zip(preds, alts)]))
            out["groups"][g]["mean_of_samples_mse"] = float(np.mean(np.concatenate(
                [(p.mean(0) - t) ** 2 for p, t in zip(preds, true)])))
    if not frames:
        return {**out, "note": "no test utterances for this setup"}
    n = np.asarray(frames, float)
    m, mp = np.asarray(sq["model"]), np.asarray(sq["mean pose"])
    out["mse"] = float(m.sum() / n.sum())
    out["mse_ci"] = metrics.bootstrap_ratio(m, n, cfg.n_boot)
    out["mean_pose_mse"] = float(mp.sum() / n.sum())
    # each test utterance's summed squared error and its values (frames x 3), so that two models scored on the
    # same utterances compare with a paired interval (`record.lookahead_curve`)
    out["per_utterance"] = {"ids": ids, "sq": [round(float(v), 6) for v in m], "values": [int(v) for v in n]}
    out["over_mean_pose"] = float(m.sum() / mp.sum())
    out["over_mean_pose_ci"] = metrics.bootstrap_ratio(m, mp, cfg.n_boot)
    if sq["floor"]:
        f = np.asarray(sq["floor"])
        out["floor_mse"] = float(f.sum() / n.sum())
        out["over_floor"] = float(m.sum() / f.sum())
        out["over_floor_ci"] = metrics.bootstrap_ratio(m, f, cfg.n_boot)
    if sq["floor"]:  # the utterances' first window (the onset, the previous turn's posture unseen) and the rest
        out["over_floor_by_part"] = {part: {"over_floor": float(np.sum(v["model"]) / np.sum(v["floor"])),
                                            "over_floor_ci": metrics.bootstrap_ratio(v["model"], v["floor"], cfg.n_boot),
                                            **blind_part(v, cfg.n_boot)}
                                     for part, v in parts.items() if np.sum(v["floor"]) > 0}
    if sq["blind floor"] and len(sq["blind floor"]) == len(m):  # a speaker model: the floor blind to the bob's side
        b = np.asarray(sq["blind floor"])
        out["floor_blind_to_bob_side_mse"] = float(b.sum() / n.sum())
        out["over_floor_blind_to_bob_side"] = float(m.sum() / b.sum())
        out["over_floor_blind_to_bob_side_ci"] = metrics.bootstrap_ratio(m, b, cfg.n_boot)
    if sq["mean of samples"]:  # the same figures for the mean of the samples
        ms = np.asarray(sq["mean of samples"])
        out["mean_of_samples"] = {"n_samples": cfg.n_samples, "mse": float(ms.sum() / n.sum()),
                                  "mse_ci": metrics.bootstrap_ratio(ms, n, cfg.n_boot),
                                  "over_mean_pose": float(ms.sum() / mp.sum()),
                                  "over_mean_pose_ci": metrics.bootstrap_ratio(ms, mp, cfg.n_boot)}
        if sq["floor"]:
            out["mean_of_samples"].update(over_floor=float(ms.sum() / f.sum()),
                                          over_floor_ci=metrics.bootstrap_ratio(ms, f, cfg.n_boot))
    return out


def blind_part(v: dict, n_boot: int) -> dict:
    """A part's MSE over the floor blind to the yaw bob's side, where a speaker model has it: what a window can know."""
    if len(v["blind floor"]) != len(v["model"]) or np.sum(v["blind floor"]) <= 0:
        return {}
    return {"over_floor_blind_to_bob_side": float(np.sum(v["model"]) / np.sum(v["blind floor"])),
            "over_floor_blind_to_bob_side_ci": metrics.bootstrap_ratio(v["model"], v["blind floor"], n_boot)}


def replicate_tables(group: str, draws: list[np.ndarray]) -> list[list[list[float]]]:
    """[delta1, delta2] of Table 1 of draw j of every utterance of one group (each (S, T, 3)), j = 0 .. S - 1."""
    return sampling.replicate_tables(draws, [group] * len(draws))[group].tolist()


def recorded_tables(root, prepared, split, k: int) -> dict:
    """Table 1 of the whole corpus, of the recorded test utterances, and of the conditional mean on them."""
    corpus = load_corpus(root)
    out = {"corpus": stats.table1(prepared.groups(norm="global")), "test_recorded": {}, "test_conditional_mean": {},
           "test_conditional_mean_blind_to_bob_side": {}, "test_true_alternative": {},
           "test_true_alternative_replicates": {}, "n_test": {}}
    for g in stats.GROUPS:
        role = g.split("_")[0]
        test = [u for u in setup_utterances(split.of("test"), g) if prepared.usable(u, role)]
        out["n_test"][g] = len(test)
        if not test:
            continue
        out["test_recorded"].update(stats.table1({g: [prepared.track(u, role) for u in test]}))
        if corpus.synthetic:
            alts = alternatives(corpus, prepared, test, g, k)
            out["test_conditional_mean"].update(stats.table1({g: [a.mean(0) for a in alts]}))
            out["test_true_alternative"].update(stats.table1({g: [a[0] for a in alts]}))
            out["test_true_alternative_replicates"][g] = replicate_tables(g, alts)  # alternative j, j = 0 .. k - 1
            blind = parity_blind(corpus, prepared, test, g, k) if role == "speaker" else alts
            out["test_conditional_mean_blind_to_bob_side"].update(stats.table1({g: [a.mean(0) for a in blind]}))
    return out


def summary_with_intervals(root, prepared, store, split, paths: dict, cfg) -> dict:
    """Notebook 08's summary on the paper models ((family, setup) -> checkpoint), bootstrap-able metrics with 95% intervals."""
    corpus = load_corpus(root)
    fam = {"BLSTM": "blstm", "prior motion": "prior_motion", "CVAE": "cvae", "CVAE (ours)": "speech_prior"}
    models = {row: {} for row in fam}
    for row, setups in scoring.TABLE_SETUPS.items():
        for s in set(setups.values()):
            if (fam[row], s) in paths:  # our CVAE's row once its models have landed
                models[row][s] = load_model(paths[(fam[row], s)])[0]
    models["window"] = WindowConfig(n_steps=cfg.n_steps, span_k=cfg.span_k, hop=cfg.train_hop)
    test = split.of("test")
    ts = scoring.build_test_set(corpus, prepared, store, test, cfg.n_alternatives)
    rows_from = scoring.predictors(models, prepared, store, split.of("train"), cfg.n_samples, cfg.seed)
    result = {}
    for role, groups in scoring.ROLE_GROUPS.items():
        floor = scoring.mse_floor(ts, groups)
        preds, mm = scoring.role_predictions(rows_from, ts, groups)
        memo = {}  # each utterance's figures, computed once for all the draws (`scoring._per_utterance`)
        rows = scoring.score_rows(preds, mm, ts, floor, groups, memo=memo)
        r = np.random.default_rng(cfg.seed)
        draws = []
        for _ in range(cfg.n_boot):  # the test utterances drawn with replacement, every row's predictions kept
            pick = {g: r.integers(0, len(ts.utts[g]), len(ts.utts[g])) for g in groups if ts.utts[g]}
            sub = scoring.TestSet({g: [ts.utts[g][i] for i in ix] for g, ix in pick.items()},
                                  {g: [ts.true[g][i] for i in ix] for g, ix in pick.items()},
                                  {g: [ts.speaker[g][i] for i in ix] for g, ix in pick.items()}, ts.features, None,
                                  ts.std_deg, {g: [ts.partner[g][i] for i in ix] for g, ix in pick.items()})
            take = lambda p: {g: [p[g][i] for i in ix] for g, ix in pick.items() if g in p}  # noqa: E731
            draws.append(scoring.score_rows({n: take(p) for n, p in preds.items()}, {n: take(m) for n, m in mm.items()},
                                            sub, floor, groups, memo=memo))
        result[role] = {}
        for name, row in rows.items():
            result[role][name] = {}
            for metric, value in row.items():
                vals = [d[name][metric] for d in draws if metric in d[name] and np.isfinite(d[name][metric])]
                ci = [float(np.percentile(vals, 2.5)), float(np.percentile(vals, 97.5))] if len(vals) > 10 else None
                result[role][name][metric] = {"value": float(value), "ci": ci}
    return result


def evaluate_all(root, prepared, store, split, paths: dict, cfg) -> dict:
    """The whole evaluation of the run: recorded tables, the summary with intervals."""
    return {"tables": recorded_tables(root, prepared, split, cfg.n_alternatives),
            "summary": summary_with_intervals(root, prepared, store, split, paths, cfg),
            "settings": {"n_samples": cfg.n_samples, "n_alternatives": cfg.n_alternatives, "n_boot": cfg.n_boot}}
