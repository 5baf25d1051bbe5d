"""The look-ahead curve of notebook 10: what a causal model loses against the offline BLSTM and the floor.

For each setup and look-ahead L, a causal LSTM (`models/causal.py`) is trained with the protocol and scored on
the held-out test utterances beside the offline BLSTM of the same setup (the paper's recombination), the
mean pose of the training tracks and, on a synthetic corpus, the floor: the best achievable error, the
recorded track against the generator's conditional mean (`truth.floor_mse` over K alternatives, through
`truth.best_mse`). All MSEs are in normalised units, averaged over the three axes. `lead_curves` reads the
record of studies/lookahead_lead.py: the same curve in two worlds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headpose_lib.core.conventions import FPS
from headpose_lib.core.sizes import CI
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.corpus.load import load_corpus
from headpose_lib.evaluation import metrics, recombination
from headpose_lib.features.store import ensure_features
from headpose_lib.models import causal
from headpose_lib.models.blstm import BLSTMConfig
from headpose_lib.models.causal import CausalConfig
from headpose_lib.models.registry import SETUPS, setup_utterances
from headpose_lib.models.windows import WindowConfig
from headpose_lib.synthetic import truth
from headpose_lib.training import cache, parallel
from headpose_lib.training.causal import ensure_causal
from headpose_lib.training.protocol import TrainConfig


WITHIN = 0.02  # "near" the offline BLSTM: a test MSE within 2% of the BLSTM's (as in studies/lookahead_lead.py)


@dataclass(frozen=True)
class CurveSizes:
    """Model sizes and protocol of the curve (`core.sizes.CI`); the BLSTM's are notebook 05's, so its cached models are reused."""

    n_steps: int = CI.n_steps
    span_k: int = CI.span_k       # the BLSTM's span
    train_hop: int = CI.train_hop
    causal_hop: int = CI.causal_hop  # the causal models' stride (notebook 10)
    n_hidden: int = CI.n_hidden   # BLSTM units per direction; the causal LSTM gets twice as many in its one direction
    n_layers: int = CI.n_layers
    batch_size: int = CI.batch_size
    max_epochs: int | None = CI.max_epochs
    patience: int = CI.patience
    seed: int = CI.seed
    n_alternatives: int = 16      # generator alternatives per test utterance for the floor


def ensure_curve_models(corpus, setups, lookaheads, sz: CurveSizes) -> dict:
    """For each setup: the offline BLSTM and its window, and the causal model and checkpoint of each look-ahead.

    All train in worker processes, one thread each and two at a time (`training/parallel.py`), as notebook 05
    trains its BLSTMs, so that their cached checkpoints are those of notebook 05; then they are loaded here.
    """
    tcfg = TrainConfig(patience=sz.patience, max_epochs=sz.max_epochs, seed=sz.seed)
    w = WindowConfig(n_steps=sz.n_steps, span_k=sz.span_k, hop=sz.train_hop)
    w1 = WindowConfig(n_steps=sz.n_steps, span_k=1, hop=sz.causal_hop)
    bm = BLSTMConfig(n_hidden=sz.n_hidden, n_layers=sz.n_layers, span_k=sz.span_k)
    causal_of = {L: CausalConfig(n_hidden=2 * sz.n_hidden, n_layers=sz.n_layers, lookahead=L) for L in lookaheads}
    parallel.ensure_all(parallel.setup_jobs(cache.ensure_blstm, corpus, setups, w, bm, tcfg, sz.batch_size)
                        + [j for L in lookaheads for j in parallel.setup_jobs(ensure_causal, corpus, setups, w1,
                                                                               causal_of[L], tcfg, sz.batch_size)])
    out = {}
    for setup in setups:
        out[setup] = {"blstm": cache.ensure_blstm(corpus, setup, w, bm, tcfg, sz.batch_size)[0], "window": w,
                      "causal": {}, "ckpts": {}}
        for L in lookaheads:
            out[setup]["causal"][L], out[setup]["ckpts"][L] = ensure_causal(corpus, setup, w1, causal_of[L], tcfg,
                                                                            sz.batch_size)
    return out


def curve(corpus, models: dict, lookaheads, sz: CurveSizes, n_boot: int = 1000) -> dict:
    """Per setup: the test MSE of the mean pose, the BLSTM, the floor and each look-ahead, with bootstrap intervals."""
    prepared, store, split = ensure_prepared(corpus), ensure_features(corpus), ensure_splits(corpus)
    c = load_corpus(corpus)
    out = {}
    for setup, ms in models.items():
        role = SETUPS[setup][0]
        test = [u for u in setup_utterances(split.of("test"), setup) if prepared.usable(u, role)]
        train = [u for u in setup_utterances(split.of("train"), setup) if prepared.usable(u, role)]
        mean = np.concatenate([prepared.track(u, role) for u in train]).mean(0)  # (3,) the best constant
        true = [prepared.track(u, role) for u in test]
        feats = [store.utterance(u) for u in test]
        sq = {"mean pose": [((mean - t) ** 2).sum() for t in true],
              "BLSTM": [((recombination.paper_predict(ms["blstm"], f, ms["window"])[0] - t) ** 2).sum()
                        for f, t in zip(feats, true)]}
        for L in lookaheads:
            sq[L] = [((causal.predict_utterance(ms["causal"][L], f) - t) ** 2).sum() for f, t in zip(feats, true)]
        n = np.asarray([t.size for t in true], float)  # values per utterance (frames x 3 axes)
        row = {k: {"mse": float(np.sum(v) / n.sum())} for k, v in sq.items()}
        if c.synthetic:
            row["floor"] = {"mse": float(truth.best_mse(c, prepared, test, role, sz.n_alternatives).mean())}
        for L in lookaheads:
            m = np.asarray(sq[L])
            row[L]["over_blstm_ci"] = metrics.bootstrap_ratio(m, np.asarray(sq["BLSTM"]), n_boot, sz.seed)
            row[L]["over_mean_pose_ci"] = metrics.bootstrap_ratio(m, np.asarray(sq["mean pose"]), n_boot, sz.seed)
        out[setup] = {"rows": row, "n_test": len(test)}
    return out


def format_curve(res: dict, lookaheads) -> str:
    """The curve as a text table: MSE and its ratios to the mean pose, the BLSTM and the floor."""
    lines = [f"{'setup':<11} {'model':<14} {'MSE':>6} {'/ mean pose':>12} {'/ BLSTM':>8} {'/ floor':>8}"]
    for setup, r in res.items():
        rows = r["rows"]
        mp, bl, fl = rows["mean pose"]["mse"], rows["BLSTM"]["mse"], rows.get("floor", {}).get("mse")
        names = ["mean pose", "BLSTM"] + list(lookaheads) + (["floor"] if fl else [])
        for k in names:
            m = rows[k]["mse"]
            label = f"causal L={k}" if isinstance(k, int) else k
            lines.append(f"{setup:<11} {label:<14} {m:6.3f} {m / mp:12.2f} {m / bl:8.2f} "
                         + (f"{m / fl:8.2f}" if fl else f"{'-':>8}"))
    return "\n".join(lines)


# ---------------------------------------------------------------- the lag and lead worlds (studies/lookahead_lead.py)

def frames_to_ms(L) -> float:
    """A look-ahead of L frames in milliseconds (L / FPS)."""
    return 1000 * int(L) / FPS


def lead_curves(rec: dict) -> dict:
    """The record of studies/lookahead_lead.py (`results.load("lookahead_lead")`) as one curve per world.

    world -> L (frames), ms, ratio (test MSE over the offline BLSTM's), ci (95% bootstrap over the test
    utterances), over_floor, floor_over_blstm, the accent nods' apex minus F0 peak (median ms over the actors)
    and n_test.
    """
    out = {}
    for name, w in rec.get("worlds", {}).items():
        ls = [int(L) for L in rec["lookaheads"] if str(L) in w["over_blstm"]]
        apex = [v["median_ms"] for k, v in w["timing_ms"].items() if k.startswith("accent_nods")]
        out[name] = {"L": ls, "ms": [frames_to_ms(L) for L in ls],
                     "ratio": [w["over_blstm"][str(L)]["ratio"] for L in ls],
                     "ci": [tuple(w["over_blstm"][str(L)]["ci"]) for L in ls],
                     "over_floor": [w["over_floor"].get(str(L)) for L in ls],
                     "floor_over_blstm": w["mse"]["floor"] / w["mse"]["BLSTM"] if "floor" in w["mse"] else None,
                     "apex_ms": float(np.median(apex)) if apex else None, "n_test": w["n_test"]}
    return out


def format_lead(curves: dict) -> str:
    """`lead_curves` as a small text table: a line per look-ahead, each world's MSE / BLSTM [95%] beside it."""
    if not curves:
        return "no record of the lag and lead worlds yet: studies/lookahead_lead.py writes results/lookahead_lead/"
    names = list(curves)
    first = curves[names[0]]
    cell = {n: {L: f"{r:.3f} [{lo:.3f}, {hi:.3f}]" for L, r, (lo, hi) in zip(c["L"], c["ratio"], c["ci"])}
            for n, c in curves.items()}
    w = 24
    lines = [f"{'L':>3} {'ms':>5}" + "".join(f"{n + ': MSE / BLSTM':>{w}}" for n in names)]
    for L, ms in zip(first["L"], first["ms"]):
        lines.append(f"{L:>3} {ms:>5.0f}" + "".join(f"{cell[n].get(L, '-'):>{w}}" for n in names))
    floor = ["-" if c["floor_over_blstm"] is None else f"{c['floor_over_blstm']:.3f}" for c in curves.values()]
    lines.append(f"{'the floor':<9}" + "".join(f"{v:>{w}}" for v in floor))
    return "\n".join(lines)


def lead_gain(curves: dict) -> dict:
    """Per world: what looking ahead buys a causal model: the best look-ahead, its MSE over L = 0's, and whether
    the two intervals (each over the BLSTM's, 95% over the test utterances) are apart ("separated")."""
    out = {}
    for name, c in curves.items():
        if 0 not in c["L"]:
            continue
        i0, best = c["L"].index(0), int(np.argmin(c["ratio"]))
        out[name] = {"best_L": c["L"][best], "best_ms": c["ms"][best], "best_over_L0": c["ratio"][best] / c["ratio"][i0],
                     "separated": bool(c["ci"][best][1] < c["ci"][i0][0])}
    return out


def format_gain(gain: dict) -> str:
    """`lead_gain` as a small text table, a line per world."""
    lines = [f"{'world':<6} {'best L':>6} {'ms':>5} {'its MSE / L = 0':>16}  intervals of L = 0 and best L"]
    lines += [f"{n:<6} {g['best_L']:>6} {g['best_ms']:>5.0f} {g['best_over_L0']:>16.3f}  "
              f"{'apart' if g['separated'] else 'overlapping'}" for n, g in gain.items()]
    return "\n".join(lines)
