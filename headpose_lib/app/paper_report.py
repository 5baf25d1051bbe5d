"""results/paper/REPORT.md and its figures, written from results.json alone: our tables beside the paper's, claim by claim."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from headpose_lib.core.atomic import atomic_path, write_text
from headpose_lib.core.conventions import AXES
from headpose_lib.core.paper import load_paper_tables
from headpose_lib.corpus import stats
from headpose_lib.evaluation import sampling

TABLES = {"blstm": ("table2_blstm", "Table 2 (BLSTM)"), "prior_motion": ("table3_prior_motion", "Table 3 (prior motion)"),
          "cvae": ("table4_cvae", "Table 4 (CVAE)")}
OURS = {"sequence_cvae": ("table4_cvae", "Table 4 with our sequence CVAE sampled from its AR(1) prior (the step before "
                                         "its speech prior, notebook 07)"),
        "speech_prior": ("table4_cvae", "Table 4 with our CVAE: the sequence CVAE sampled from its speech prior (our "
                                        "addition, notebook 07)")}
PAPER_SETUPS = {  # which of our models fills each group of the paper's table
    "blstm": {g: g for g in stats.GROUPS},
    "prior_motion": {"speaker_A": "speaker_A", "speaker_B": "speaker_B", "listener_A": "listener_AB",
                     "listener_B": "listener_AB"},
    "cvae": {"speaker_A": "speaker_AB", "speaker_B": "speaker_AB", "listener_A": "listener_AB",
             "listener_B": "listener_AB"},
}
PAPER_SETUPS["sequence_cvae"] = PAPER_SETUPS["speech_prior"] = PAPER_SETUPS["cvae"]
BUDGET_MIN = 40  # issue 12: no model trains for more than 40 minutes on this machine


def family_table(res: dict, family: str) -> dict | None:
    """Our Table 2, 3 or 4: each group from the model the paper used for it; None until those models exist."""
    out = {}
    for g, s in PAPER_SETUPS[family].items():
        entry = res["models"].get(f"{family}/{s}")
        if entry is None or "table" not in entry["test"]["groups"].get(g, {}):
            return None
        out[g] = entry["test"]["groups"][g]["table"]
    return out


def mean_abs_log(table: dict, reference: dict) -> float:
    """Mean |log ratio| of a table's cells to a reference table's (0 = the same deltas)."""
    return float(np.abs(np.log(stats.ratio_table(table, reference))).mean())


def md_table(ours: dict, ref: dict, paper: dict, paper_ref: dict, title: str) -> list[str]:
    """Markdown rows: ours, our ratio to the recorded test utterances, the paper's, and the paper's ratio."""
    a, r, p, pr = (stats.as_array(t) for t in (ours, ref, paper, paper_ref))
    lines = [f"**{title}** (normalised units per frame; ratio = prediction / recorded)", "",
             "| group | delta | axis | ours | recorded test | ours / recorded | paper | paper / paper's Table 1 |",
             "|---|---|---|---|---|---|---|---|"]
    for gi, g in enumerate(stats.GROUPS):
        for di, d in enumerate(("delta1", "delta2")):
            for k, ax in enumerate(AXES):
                lines.append(f"| {g} | {d} | {ax} | {a[gi, di, k]:.3f} | {r[gi, di, k]:.3f} | "
                             f"{a[gi, di, k] / r[gi, di, k]:.2f} | {p[gi, di, k]:.2f} | {p[gi, di, k] / pr[gi, di, k]:.2f} |")
    return lines + [""]


def claims(res: dict) -> list[tuple[str, str, str]]:
    """(claim, holds / does not hold / not measured, the numbers) for each claim of the paper and goal of ours."""
    out = []
    m = res["models"]
    ref = res.get("evaluation", {}).get("tables", {}).get("test_recorded")
    cond = res.get("evaluation", {}).get("tables", {}).get("test_conditional_mean")

    m = {k: e for k, e in m.items() if "mse" in e["test"] and e["family"] in TABLES}  # the paper's, with test utterances
    point = {k: e["test"].get("mean_of_samples", e["test"]) for k, e in m.items()}  # a CVAE predicts by its samples' mean

    def beats(keys):
        """Whether every model's interval of MSE / mean pose lies below 1, and those figures."""
        ok = all(point[k]["over_mean_pose_ci"][1] < 1 for k in keys)
        return ok, ", ".join(f"{k}{' (mean of samples)' if point[k] is not m[k]['test'] else ''} "
                             f"{point[k]['over_mean_pose']:.2f} [{point[k]['over_mean_pose_ci'][0]:.2f}, "
                             f"{point[k]['over_mean_pose_ci'][1]:.2f}]" for k in keys)

    speakers = [k for k, e in m.items() if e["role"] == "speaker"]
    if speakers:
        worst = max(speakers, key=lambda k: point[k]["over_mean_pose_ci"][1])
        ok, figs = beats(speakers)
        out.append(("Every speaker model beats the mean pose on held-out utterances (section 7; our goal)", verdict_of(ok),
                    figs + f" (MSE / mean pose; worst {worst})"))
    listeners = [k for k, e in m.items() if e["role"] == "listener"]
    if listeners:
        ok, figs = beats(listeners)
        out.append(("The listener's head motion is predicted from the speaker's speech (abstract): every listener model "
                    "beats the mean pose", verdict_of(ok), figs + " (MSE / mean pose)"))
    blind_claim = (" by a predictor blind to the side of the speaking yaw bob, which alternates syllable by syllable "
                   "from the utterance's start and which no 129-frame window can count (our diagnosis of the goal above)")
    for over, claim in (("over_floor", ""), ("over_floor_blind_to_bob_side", blind_claim)):
        sb = [k for k in ("blstm/speaker_A", "blstm/speaker_B") if k in m and over in m[k]["test"]]
        if sb:
            out.append((f"Speaker BLSTM test MSE at most 1.1 times the best achievable{claim or ' (our goal)'}",
                        verdict_of(all(m[k]["test"][over] <= 1.1 for k in sb)),
                        ", ".join(f"{k} {m[k]['test'][over]:.2f} [{m[k]['test'][over + '_ci'][0]:.2f}, "
                                  f"{m[k]['test'][over + '_ci'][1]:.2f}]" for k in sb) + " (MSE / floor)"))
    sb = [k for k in ("blstm/speaker_A", "blstm/speaker_B") if k in m and "after it" in m[k]["test"].get("over_floor_by_part", {})]
    if sb:
        parts = {k: m[k]["test"]["over_floor_by_part"] for k in sb}
        out.append(("Speaker BLSTM test MSE at most 1.1 times the best achievable after the first 129 frames of each "
                    "utterance, where the head still carries the previous turn, which the model never hears (our "
                    "diagnosis of the goal above)", verdict_of(all(p["after it"]["over_floor"] <= 1.1 for p in parts.values())),
                    "; ".join(f"{k}: after the first window {p['after it']['over_floor']:.2f} "
                              f"[{p['after it']['over_floor_ci'][0]:.2f}, {p['after it']['over_floor_ci'][1]:.2f}], "
                              f"in it {p['first window']['over_floor']:.2f}" for k, p in parts.items()) + " (MSE / floor)"))
    sb = [k for k in sb if "over_floor_blind_to_bob_side" in m[k]["test"]["over_floor_by_part"]["after it"]]
    if sb:  # both at once: what a 129-frame window can know
        after = {k: m[k]["test"]["over_floor_by_part"]["after it"] for k in sb}
        out.append(("Speaker BLSTM test MSE at most 1.1 times the best achievable by a window model: after the first "
                    "129 frames and blind to the yaw bob's side (our diagnosis of the goal above)",
                    verdict_of(all(p["over_floor_blind_to_bob_side"] <= 1.1 for p in after.values())),
                    ", ".join(f"{k} {p['over_floor_blind_to_bob_side']:.2f} [{p['over_floor_blind_to_bob_side_ci'][0]:.2f}, "
                              f"{p['over_floor_blind_to_bob_side_ci'][1]:.2f}]" for k, p in after.items()) + " (MSE / floor)"))
    if all(k in m for k in ("blstm/speaker_A", "blstm/speaker_B", "blstm/speaker_AB")) and all(
            "mse" in m[f"blstm/{s}"]["test"]["groups"].get(s, {}) and "mse" in m["blstm/speaker_AB"]["test"]["groups"].get(s, {})
            for s in ("speaker_A", "speaker_B")):
        single = sum(m[f"blstm/{s}"]["test"]["groups"][s]["mse"] for s in ("speaker_A", "speaker_B"))
        comb = sum(m["blstm/speaker_AB"]["test"]["groups"][s]["mse"] for s in ("speaker_A", "speaker_B"))
        out.append(("A BLSTM works better for a single actor than for both (section 4.1)", verdict_of(single < comb),
                    f"summed MSE over speaker A and B test groups: single-actor models {single:.3f}, combined model {comb:.3f}"))
    blstm = family_table(res, "blstm")
    blind = res.get("evaluation", {}).get("tables", {}).get("test_conditional_mean_blind_to_bob_side")
    for mean, claim in ((cond, " (our goal)"), (blind, " blind to the yaw bob's side (our diagnosis of the goal above)")):
        if blstm and mean:
            sp = stats.as_array(blstm)[:2] / stats.as_array(mean)[:2]  # (2 speaker groups, 2 deltas, 3 axes)
            n_ok = int((np.abs(sp - 1) <= 0.25).sum())
            out.append((f"The speaker BLSTM's delta statistics are within 25% of the conditional mean's{claim} in at "
                        "least 8 of 12 speaker cells", verdict_of(n_ok >= 8), f"{n_ok} of 12 cells; ratios "
                        + ", ".join(f"{v:.2f}" for v in sp.ravel())))
    if ref:
        fams = {f: family_table(res, f) for f in TABLES}
        for f, t in fams.items():
            if t is None:
                continue
            r = stats.ratio_table(t, ref)
            out.append((f"{TABLES[f][1]}: predictions a little smoother than the recorded motion (section 7)",
                        verdict_of(0.2 <= np.median(r) < 1), f"median ratio to the recorded test utterances "
                        f"{np.median(r):.2f}; {int((r < 1).sum())} of 24 cells below 1; range {r.min():.2f}-{r.max():.2f}"))
        if fams["prior_motion"] is not None:
            r = stats.ratio_table(fams["prior_motion"], ref)
            out.append(("Prior motion: smoother still with the combined listener model (section 7.2)",
                        verdict_of(np.median(r[2:]) < np.median(r[:2])),
                        f"median ratio speakers {np.median(r[:2]):.2f}, listeners (combined model) {np.median(r[2:]):.2f}"))
        if all(t is not None for t in fams.values()):
            d = {f: mean_abs_log(t, ref) for f, t in fams.items()}
            out.append(("The CVAE's delta statistics are the closest to the corpus (section 7.3)",
                        verdict_of(min(d, key=d.get) == "cvae"),
                        "mean |log ratio| to the recorded test utterances: " + ", ".join(f"{f} {v:.2f}" for f, v in d.items())))
    return out + cvae_goals(res) + budget_claims(res)


def cvae_goals(res: dict) -> list[tuple[str, str, str]]:
    """Issue 14's goals for the paper's CVAE and ours (with its speech prior), where their models and the evaluation
    are there; and the cells and the speed of our sequence CVAE sampled from its AR(1) prior, the step before.

    A role whose model has not landed yet leaves its goals "not measured", with the other role's figures."""
    out = []
    tables = res.get("evaluation", {}).get("tables", {})
    summary = res.get("evaluation", {}).get("summary", {})
    true = tables.get("test_true_alternative")
    roles = ("speaker", "listener")
    if not true or not all("true alternative" in summary.get(r, {}) for r in roles):
        return out
    for family, row, name in (("cvae", "CVAE", "the paper's CVAE"), ("sequence_cvae", None, "our sequence CVAE sampled "
                              "from its AR(1) prior (the step before)"), ("speech_prior", "CVAE (ours)", "our CVAE (speech prior)")):
        have = [r for r in roles if f"{family}/{r}_AB" in res["models"] and (row is None or row in summary[r])]
        if not have:
            continue

        def verdict(ok: bool) -> str:
            return verdict_of(ok) if len(have) == len(roles) else f"not measured ({' and '.join(set(roles) - set(have))} " \
                                                                  f"model not landed yet)"
        ratios = {g: np.array([res["models"][f"{family}/{PAPER_SETUPS[family][g]}"]["test"]["groups"][g]["table"][d]
                               for d in ("delta1", "delta2")]) / np.array([true[g]["delta1"], true[g]["delta2"]])
                  for g in stats.GROUPS if g.split("_")[0] in have}  # group -> (2 deltas, 3 axes) sample / true
        r = np.stack(list(ratios.values()))
        n_ok = sampling.cells_within(r)
        out.append((f"Issue 14, {name}: delta statistics within 25% of the true alternatives' in at least 16 of 24 "
                    "cells", verdict(n_ok >= 16), f"{n_ok} of {r.size} cells; median ratio {np.median(r):.2f}; ratios "
                    "(delta 1 then delta 2, x y z) " + ", ".join(f"{g} " + " / ".join(" ".join(f"{v:.3f}" for v in d)
                                                                                    for d in a) for g, a in ratios.items())
                    + replicate_note(res, family, have)))
        speed = {role: (summary[role][row]["speed deg/s"]["value"] if row else model_speed(res, family, f"{role}_AB"))
                 / summary[role]["true alternative"]["speed deg/s"]["value"] for role in have}
        out.append((f"Issue 14, {name}: speed within 25% of the truth's", verdict(all(abs(v - 1) <= 0.25 for v in
                    speed.values())), ", ".join(f"{k} {v:.2f} of the true alternatives'" for k, v in speed.items())))
        if row is None:
            continue
        spread = {role: summary[role][row]["spread / true"]["value"] for role in have}
        out.append((f"Issue 14, {name}: spread across samples 0.75-1.33 of the true spread",
                    verdict(all(0.75 <= v <= 1.33 for v in spread.values())),
                    ", ".join(f"{k} {v:.2f}" for k, v in spread.items())))
        mean = {f"{role}_AB": res["models"][f"{family}/{role}_AB"]["test"]["mean_of_samples"]["mse"]
                / res["models"][f"blstm/{role}_AB"]["test"]["mse"] for role in have}
        n = res["models"][f"{family}/{have[0]}_AB"]["test"]["mean_of_samples"]["n_samples"]
        out.append((f"Issue 14, {name}: the mean of {n} samples within 1.15 times the BLSTM's MSE",
                    verdict(all(v <= 1.15 for v in mean.values())),
                    ", ".join(f"{k} {v:.2f} of blstm/{k}" for k, v in mean.items())))
    return out


def replicate_note(res: dict, family: str, have: list[str]) -> str:
    """The cell count for sample j against true alternative j over every replicate j, and two true draws' count."""
    true = res["evaluation"]["tables"].get("test_true_alternative_replicates", {})
    groups = [g for g in stats.GROUPS if g.split("_")[0] in have]
    mine = {g: res["models"][f"{family}/{PAPER_SETUPS[family][g]}"]["test"]["groups"][g].get("replicate_tables")
            for g in groups}
    if not all(mine.values()) or not all(g in true for g in groups):
        return ""  # results.json from before the replicates were recorded
    true = {g: true[g] for g in groups}
    counts, ceiling = sampling.replicate_counts(mine, true), sampling.ceiling_counts(true)
    n = len(counts)
    return (f"; over {n} replicates (sample j against true alternative j) {min(counts)}-{max(counts)} cells, median "
            f"{np.median(counts):g}, at least 16 in {sum(c >= 16 for c in counts)} of {n}; one true alternative against "
            f"another: {min(ceiling)}-{max(ceiling)} cells")


def model_speed(res: dict, family: str, setup: str) -> float:
    """A model's mean speed in deg/s over its test utterances, from its groups (one sample per utterance)."""
    groups = [g for g in res["models"][f"{family}/{setup}"]["test"]["groups"].values() if "speed_deg_s" in g]
    return sum(g["speed_deg_s"] * g["n_test"] for g in groups) / sum(g["n_test"] for g in groups)


def verdict_of(ok: bool) -> str:
    """holds / does not hold."""
    return "holds" if ok else "does not hold"


def figure_ratios(res: dict, path: Path) -> Path | None:
    """Heatmaps of Tables 2-4 / the recorded test Table 1, ours above the paper's own ratios."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ref = res.get("evaluation", {}).get("tables", {}).get("test_recorded")
    if not ref:
        return None
    paper = load_paper_tables()
    fig, axes = plt.subplots(2, 3, figsize=(13, 5.5), constrained_layout=True)
    for j, (f, (key, title)) in enumerate(TABLES.items()):
        ours = family_table(res, f)
        for i, (tab, who) in enumerate(((ours, ref), (paper[key], paper["table1_corpus"]))):
            ax = axes[i, j]
            if tab is None:
                ax.set_axis_off()
                continue
            r = stats.ratio_table(tab, who).reshape(4, 6)  # (group, delta x axis)
            im = ax.imshow(np.log2(r), cmap="RdBu_r", vmin=-2, vmax=2)
            for (a, b), v in np.ndenumerate(r):
                ax.text(b, a, f"{v:.2f}", ha="center", va="center", fontsize=7)
            ax.set_xticks(range(6), [f"d{d} {x}" for d in (1, 2) for x in AXES], fontsize=8)
            ax.set_yticks(range(4), stats.GROUPS, fontsize=8)
            ax.set_title(f"{title}, {'ours (paper scale)' if i == 0 else 'the paper'}", fontsize=9)
    fig.colorbar(im, ax=axes, label="log2(prediction / recorded)")
    fig.suptitle("Delta statistics of the predictions relative to the recorded motion: blue is smoother, red rougher")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return path


def figure_mse(res: dict, path: Path) -> Path | None:
    """Test MSE of every model over its best achievable (the floor), with the mean pose beside it."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [(k, e["test"]) for k, e in res["models"].items() if "over_floor" in e["test"] and e["family"] in TABLES]
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(10, 3.8), constrained_layout=True)
    x = np.arange(len(rows))
    v = np.array([t["over_floor"] for _, t in rows])
    ci = np.array([t["over_floor_ci"] for _, t in rows])
    ax.bar(x - 0.2, v, 0.4, yerr=[v - ci[:, 0], ci[:, 1] - v], capsize=3, label="model")
    ax.bar(x + 0.2, [t["mean_pose_mse"] / t["floor_mse"] for _, t in rows], 0.4, color="tab:grey", label="mean pose")
    ax.axhline(1, color="k", lw=1, ls="--", label="best achievable (conditional mean)")
    ax.set_xticks(x, [k.replace("/", "\n") for k, _ in rows], fontsize=8)
    ax.set_ylabel("test MSE / best achievable")
    ax.set_title("Paper scale: test MSE over the best achievable error (95% bootstrap intervals over test utterances)")
    ax.legend(fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return path


WHY = """Why these sizes. The paper fixes the window (n = 129, k = 9), the prior (45 frames), the latent (3) and the
protocol (RMSprop, patience 5, learning rate divided by 10 down to 1e-5, no epoch cap), not the width, the training
hop or the batch. On two CPU cores the protocol's 20-40 epochs must fit 40 minutes a model, which bounds one epoch
to about a minute. `bench/bench_training.py` measured train() at n = 129, k = 9 on this machine at 50k frames/s
with 128 units, 80k with 64 and 184k with 32 (bfloat16, batch 128; 2.0x, 1.4x and 1.4x today's float32 batch of
32). A single-actor epoch at hop 8 is about 46k windows of 129 frames, 5.9M frames: 2 minutes at 128 units, 74 s at
64 and 32 s at 32, and the combined setups and the CVAE cost twice that and more. So: 32 units per direction, a hop
of 12 frames (about 31k windows a single-actor epoch and 62k a combined one, just under the paper's 7e4-3e5),
batches of 128 under bfloat16 autocast. `bench/bench_autocast.py` (notebook 05's BLSTM at CI size, three seeds,
each run's best weights scored in float32) finds the precision harmless: bfloat16 moves the validation loss by
+0.0002 against a seed sd of 0.014. The batch is not free under a cap: batch 128 in the same 8 epochs, a quarter of
the updates, costs +0.017, about one seed sd. The paper-scale runs have no epoch cap and go on until the protocol
ends, and there smaller batches did no better on the one model measured: `bench/bench_speaker_width.py --hidden 64
--batch 32 --setups speaker_A` trains the speaker_A BLSTM with batches of 32 (19 epochs), and it ends at a best
validation loss of 0.4306 and a test MSE of 1.16 times the floor, against 0.4283 and 1.16 with 128 (the table). The
training time of every model is in the table, and the claims say which exceed 40 minutes. Nor does a larger batch
bring the paper's CVAEs within it: `bench/bench_cvae_batch.py --corpus data/paper --layers 2 --profile 20` (the
2-layer decoder both CVAEs then had) finds batch 256 1.18 and 1.21 times as many training windows a second as 128
in two runs (512: 0.80 and 1.07), and three quarters of a training step in the LSTM kernels themselves (the oneDNN
RNN layers: 51% backward, 25% forward), but the batch of 256 halves the updates of an epoch. Trained so at this
scale (`headpose paper --only cvae/listener_AB` at commit 8ee4bb0, since reverted), the listener CVAE left its
first lr phase after 31 epochs at a best validation loss of 92.1 (78.5 after 39 with 128), and after 66 epochs and
35.7 minutes it was still in the second, at 81.8 against 74.3 at the end of the 128 run: it would have fitted worse
and still exceeded 40 minutes, so it was stopped there. A shallower decoder fits the budget, and keeps the
listener's result but not the speaker's. The paper says only that the CVAE's encoder and decoder are BLSTMs
(section 4.3), and a decoder layer is about a third of a training step. `bench/bench_cvae_depth.py --layers 1`
trains the paper's CVAEs with a 1-layer decoder, as deep as their encoder, and everything else as here:
cvae/listener_AB then took 57 epochs in 26.0 minutes and cvae/speaker_AB 60 in 27.2, against 45.0 and 35.7 minutes
with two layers. The listener's test figures stay: one sample at 2.21 times the floor against 2.20 with two layers,
the mean of 16 samples at 1.32 against 1.35, spread 0.92 of the true against 0.94. The speaker's do not: its best
validation loss is a little lower (67.20 against 67.92), but sampled from the prior, as Table 4 is, one sample
lands at 3.36 times the floor against 2.28, the mean of 16 at 1.96 against 1.41, with a spread of 1.22 of the true
against 0.95. So each CVAE has the depth that keeps its result within 40 minutes, as the speaker BLSTMs have their
own width: the listener's decoder 1 layer (`listener_cvae_layers`; the table's model is the bench's, which `make
paper` found in the checkpoint cache), the speaker's 2 (`n_layers`). The causal models of notebook 09 (our
addition) use the same window, hop, batch and protocol, with 64 units in their one direction: as many as the
BLSTM's two directions together.

The speaker BLSTMs of Table 2 (speaker_A, speaker_B, speaker_AB) have 64 units per direction. At 32 they stayed
at 1.20, 1.13 and 1.15 times the best achievable error, while the causal speaker models with 64 units in one
direction reached 1.13-1.14 on speaker_A, which pointed at the width. A combined speaker epoch at 64 units takes
about 50 s on two cores (30-38 s a single-actor one), well within the budget; the table has the 64-unit models'
figures. Our sequence CVAE keeps its 32-unit combined BLSTM as its mean path.

Our CVAE's speech prior (notebook 07; `speech_prior/speaker_AB` and `speech_prior/listener_AB`) is fitted after
its sequence CVAE, which it holds frozen, on the same training windows with the same protocol and batch: a
32-unit BLSTM over the features and a 32-unit LSTM over the segments. The sequence CVAE's rows are those of
its AR(1) prior, kept as the step before; the summary's "CVAE (ours)" row and issue 14's goals for ours are
the speech prior's. `bench/bench_prior_gap.py` (results/cvae_diagnosis/prior_gap.md, validation utterances)
measures what the AR(1) prior left out. `bench/bench_autocast.py --model speech_prior` (notebook 07's prior at CI
size) finds its precision harmless as well (+0.018 against a seed sd of 0.031), but not the batch under the cap:
batch 128 in 8 epochs ends at -0.54 against float32's -0.82, because the prior is still improving when the cap
stops it. At the paper's scale the two priors ran their protocol to its end (139 and 180 epochs)."""


SUMMARY_METRICS = ("MSE / floor", "mismatch / MSE", "FD d1 / true", "speed deg/s", "stats |log|", "spread / true", "coupling")


def summary_tables(summary: dict) -> list[str]:
    """Notebook 08's summary at this scale as markdown, a table per role: value [95% bootstrap interval]."""
    lines = []
    for role, rows in summary.items():
        cols = [m for m in SUMMARY_METRICS if any(m in r for r in rows.values())]
        lines += [f"## Notebook 08's summary, {role}s (test utterances, 95% bootstrap intervals)", "",
                  "| row | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
        for name, r in rows.items():
            cells = [("-" if m not in r else f"{r[m]['value']:.3f}" + (f" [{r[m]['ci'][0]:.3f}, {r[m]['ci'][1]:.3f}]"
                      if r[m]["ci"] else "")) for m in cols]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def live_table(curve: dict) -> list[str]:
    """Notebook 09's look-ahead curve (our addition): the causal models' test MSE by setup and look-ahead."""
    if not curve:
        return []
    lines = ["", "## A live head: causal models by look-ahead (our addition, notebook 09)", "",
             "A unidirectional LSTM reads the speech in order and predicts each frame once it has read L frames past "
             "it; the offline BLSTM reads the whole utterance. Test MSE in normalised units, on the same test "
             "utterances as the BLSTM of the same setup.", "",
             "| setup | L (frames) | L (ms) | test MSE [95%] | / mean pose | / best achievable | / offline BLSTM | epochs |",
             "|---|---|---|---|---|---|---|---|"]
    for setup, by_l in curve.items():
        for L, r in sorted(by_l.items(), key=lambda kv: int(kv[0])):
            fl = f"{r['over_floor']:.2f}" if r.get("over_floor") is not None else "-"
            ob = f"{r['over_blstm']:.2f}" if r.get("over_blstm") is not None else "-"
            lines.append(f"| {setup} | {L} | {int(L) * 1001 / 60:.0f} | {r['mse']:.3f} [{r['mse_ci'][0]:.3f}, "
                         f"{r['mse_ci'][1]:.3f}] | {r['over_mean_pose']:.2f} | {fl} | {ob} | {r['epochs']} |")
    return lines


def mse_cells(t: dict) -> str:
    """The table cells test MSE [95%] | / mean pose [95%] | / best achievable [95%] of one scored prediction."""
    fl = f"{t['over_floor']:.2f} [{t['over_floor_ci'][0]:.2f}, {t['over_floor_ci'][1]:.2f}]" if "over_floor" in t else "-"
    return (f"{t['mse']:.3f} [{t['mse_ci'][0]:.3f}, {t['mse_ci'][1]:.3f}] | {t['over_mean_pose']:.2f} "
            f"[{t['over_mean_pose_ci'][0]:.2f}, {t['over_mean_pose_ci'][1]:.2f}] | {fl}")


DELTA_GOAL = """Why the speaker BLSTM's delta goal fails (our diagnosis; `bench/bench_seams.py`, results/blstm_diagnosis/seams.md,
on the shipped models and the same test utterances). Of the five cells out, four are yaw: the BLSTM's yaw deltas
are 0.04-0.39 of the conditional mean's at every inference hop, and with the paper's 0.35-0.68 of the mean blind
to the bob's side (the claim above). The fifth, speaker_B's delta 2 roll at 3.12, comes from the seams between the
paper's windows. A Table cell is the median over utterances of the largest |delta| each reaches, and where one
window ends and the next begins the prediction jumps: the largest |delta 2| of an utterance's nod or roll lies at
a seam (within k // 2 + 1 frames, as far as two windows' spans mix) in 70-84% of the utterances (yaw 26% and 58%),
against 6.8-6.9% of the frames that lie there. With windows 12 frames apart the cell falls to 1.66, with one at
every frame to 1.14, and in one pass over the whole utterance (no seams, but longer than any window it trained on)
to 1.27, while other cells fall below 0.75 (speaker_B's delta 2 nod to 0.72, 0.52 and 0.56): 6, 7 and 6 of 12
cells, against 7 with the paper's recombination, which the tables keep (section 7). Nor do the seams hold back the
MSE goal: with windows 12 frames apart the MSE is 1.14 and 1.11 times the floor (speaker_A, speaker_B), with one
at every frame 1.15 and 1.13, and in one pass 1.14 and 1.13, against 1.16 and 1.13 side by side: what a model
trained on 129-frame windows misses, it misses however it is read."""

TIMING = ("Training is the sum of the epochs' times (each epoch's training and validation), over every session that "
          "ran the model: a resumed run's last process (`wall_s` in results.json) saw only its own epochs. Time per "
          "epoch is that sum over the epochs. One model's epochs cost the same work, yet the same epoch takes 1.5 "
          "times longer in a slow hour on this machine than in a fast one, with nothing else running (cvae/listener_AB "
          "with a 2-layer decoder, trained again from scratch by `headpose paper --only cvae/listener_AB` over two "
          "sessions, to the same weights bit for bit: epochs 1-9 took 39-44 s, epochs 10-29 48-71 s, and epochs "
          "30-57, a day later, 35-44 s), so a model's time says how long it took, not what it costs.")


def training_minutes(e: dict) -> float:
    """A model's training time in minutes: its epochs' times summed over every session that ran it."""
    return e["train_seconds"] / 60


def timing(e: dict) -> str:
    """The training (min) and s / epoch cells of a model's row."""
    return f"{training_minutes(e):.1f} | {e['train_seconds'] / max(e['epochs'], 1):.0f}"


def budget_claims(res: dict) -> list[tuple[str, str, str]]:
    """Issue 12's budget, every model of Tables 2-4 within BUDGET_MIN minutes of training; and ours beside it."""
    out = []
    for name, keep, whose in (("Every model of Tables 2-4 (with the combined BLSTMs) trains within", lambda f: f in TABLES,
                                "issue 12's goal"),
                               ("Our additions (notebooks 07 and 09) train within", lambda f: f not in TABLES,
                                "issue 12's budget for the paper's models, held to ours")):
        mins = {k: training_minutes(e) for k, e in res["models"].items() if keep(e["family"])}
        if not mins:
            continue
        over = {k: v for k, v in mins.items() if v > BUDGET_MIN}
        longest = max(mins, key=mins.get)
        out.append((f"{name} {BUDGET_MIN} minutes on this machine ({whose})", verdict_of(not over),
                    ("over it: " + ", ".join(f"{k} {v:.1f} min" for k, v in sorted(over.items(), key=lambda kv: -kv[1]))
                     if over else f"the longest {longest} {mins[longest]:.1f} min") + f"; {len(mins)} models"))
    return out


def write_report(res: dict, out: Path) -> Path:
    """REPORT.md and the figures beside it."""
    paper = load_paper_tables()
    figs = [p for p in (figure_ratios(res, out / "delta_ratios.png"), figure_mse(res, out / "mse_over_floor.png")) if p]
    lines = ["# Results at the paper's scale", "",
             f"Written by `make paper` (`headpose paper`) from `results.json`; corpus `{res['corpus']['path']}` "
             f"(fingerprint {res['corpus']['fingerprint'][:12]}, splits {res['corpus']['splits']}).", "",
             "## Models", "",
             "| model | epochs | training (min) | s / epoch | windows / epoch | best val | test MSE [95%] | / mean pose [95%] | / best achievable [95%] | size (kB) | commit |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, e in res["models"].items():
        t = e["test"]
        if "mse" not in t:
            lines.append(f"| {k} | {e['epochs']} | {timing(e)} | {e['train_windows_per_epoch']} | "
                         f"{e['best_val_loss']:.4f} | no test utterances | - | - | {e['checkpoint_bytes'] / 1024:.0f} | {e['commit']} |")
            continue
        lines.append(f"| {k}{' (one sample)' if 'mean_of_samples' in t else ''} | {e['epochs']} | {timing(e)} | "
                     f"{e['train_windows_per_epoch']} | {e['best_val_loss']:.4f} | {mse_cells(t)} | "
                     f"{e['checkpoint_bytes'] / 1024:.0f} | {e['commit']} |")
        if "mean_of_samples" in t:
            lines.append(f"| {k} (mean of {t['mean_of_samples']['n_samples']} samples) | | | | | | "
                         f"{mse_cells(t['mean_of_samples'])} | | |")
    lines += ["", TIMING]
    settings = {k: v for e in res["models"].values() for k, v in e["settings"].items()}  # each model's own fields too
    if settings:
        lines += ["", "Settings: " + ", ".join(f"{k} = {v}" for k, v in settings.items()), "", WHY, ""]
    tables = res.get("evaluation", {}).get("tables", {})
    if tables.get("test_recorded"):
        lines += ["## Tables 2-4 beside the paper's", ""]
        for f, (key, title) in {**TABLES, **OURS}.items():
            ours = family_table(res, f)
            if ours:
                lines += md_table(ours, tables["test_recorded"], paper[key], paper["table1_corpus"], title)
        if tables.get("test_conditional_mean"):
            lines += md_table(tables["test_conditional_mean"], tables["test_recorded"], paper["table1_corpus"],
                              paper["table1_corpus"], "The generator's conditional mean (the best MSE predictor) "
                              "on the test utterances; the paper column is its Table 1")
    lines += summary_tables(res.get("evaluation", {}).get("summary", {}))
    lines += ["## The paper's claims at this scale", "", "| claim | at the paper's scale | numbers |", "|---|---|---|"]
    lines += [f"| {c} | {v} | {n} |" for c, v, n in claims(res)]
    lines += ["", DELTA_GOAL]
    lines += live_table(res.get("live", {}))
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figs] + [""]
    write_text(out / "REPORT.md", "\n".join(lines))
    return out / "REPORT.md"


def scale_summary(res: dict, family: str, code_fp: str | None = None) -> str:
    """The paper-scale results of one family as text, beside the notebooks' CI-size numbers; `*` marks older code."""
    rows = [(k, e) for k, e in res.get("models", {}).items() if e["family"] == family and "mse" in e["test"]]
    if not rows:
        return f"no paper-scale results for {family} yet: `make paper` writes them to results/paper/"
    lines = [f"paper scale ({family}, results/paper/results.json): test MSE [95%], MSE / mean pose, MSE / best achievable",
             f"{'setup':<14} {'epochs':>6} {'MSE':>22} {'/ mean pose':>12} {'/ best':>8}"]
    older = False
    for k, e in rows:
        t, mark = e["test"], "*" if code_fp is not None and e["code_fingerprint"] != code_fp else ""
        older |= bool(mark)
        lines.append(f"{e['setup'] + mark:<14} {e['epochs']:>6} {t['mse']:>9.3f} [{t['mse_ci'][0]:.3f}, {t['mse_ci'][1]:.3f}]"
                     f" {t['over_mean_pose']:>12.2f} {t.get('over_floor', float('nan')):>8.2f}")
        if "mean_of_samples" in t:  # one sample is a draw; the mean of the samples is the prediction under MSE
            ms = t["mean_of_samples"]
            lines.append(f"{'  mean of ' + str(ms['n_samples']):<14} {'':>6} {ms['mse']:>9.3f} [{ms['mse_ci'][0]:.3f}, "
                         f"{ms['mse_ci'][1]:.3f}] {ms['over_mean_pose']:>12.2f} {ms.get('over_floor', float('nan')):>8.2f}")
    if older:
        lines.append("* trained by earlier training code (commit in results.json): `make paper` trains it again")
    table = family_table(res, family)
    ref = res.get("evaluation", {}).get("tables", {}).get("test_recorded")
    if table and ref:
        lines.append(f"delta statistics / recorded test utterances: median {np.median(stats.ratio_table(table, ref)):.2f}")
    return "\n".join(lines)
