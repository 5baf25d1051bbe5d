"""The paper-scale record read back: our Tables 2-4 from results/paper/results.json, the paper's claims one by one.

Everything here reads the dict of results.json (`core.results.load("paper")`) and computes nothing from a model,
so a notebook can set its CI-size figures beside the paper-scale ones, and `headpose paper --report-only` can
write REPORT.md from the same functions. A claim is (claim, verdict, the numbers behind it).
"""

from __future__ import annotations

import numpy as np

from headpose_lib.corpus import stats
from headpose_lib.evaluation import metrics, sampling
from headpose_lib.training.fingerprint import code_fingerprint, family_code, same_training

TABLES = {"blstm": ("table2_blstm", "Table 2 (BLSTM)"), "prior_motion": ("table3_prior_motion", "Table 3 (prior motion)"),
          "cvae": ("table4_cvae", "Table 4 (CVAE)")}
OURS = {"sequence_cvae": ("table4_cvae", "our sequence CVAE, AR(1) prior"),
        "speech_prior": ("table4_cvae", "our CVAE (speech prior)")}
PAPER_SETUPS = {  # which of our models fills each group of the paper's table
    "blstm": {g: g for g in stats.GROUPS},
    "prior_motion": {"speaker_A": "speaker_A", "speaker_B": "speaker_B", "listener_A": "listener_AB",
                     "listener_B": "listener_AB"},
    "cvae": {"speaker_A": "speaker_AB", "speaker_B": "speaker_AB", "listener_A": "listener_AB",
             "listener_B": "listener_AB"},
}
PAPER_SETUPS["sequence_cvae"] = PAPER_SETUPS["speech_prior"] = PAPER_SETUPS["cvae"]
BUDGET_MIN = 40  # minutes of training a model of Tables 2-4 may take on two CPU cores
# the sampling families: (family, row of the summary or None, name); our sequence CVAE's AR(1) prior has no row
SAMPLERS = (("cvae", "CVAE", "the paper's CVAE"), ("sequence_cvae", None, "our sequence CVAE, AR(1) prior"),
            ("speech_prior", "CVAE (ours)", "our CVAE (speech prior)"))


def verdict_of(ok: bool) -> str:
    """holds / does not hold."""
    return "holds" if ok else "does not hold"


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


def _interval(t: dict, key: str) -> str:
    """A figure and its 95% interval, two decimals."""
    return f"{t[key]:.2f} [{t[key + '_ci'][0]:.2f}, {t[key + '_ci'][1]:.2f}]"


def claims(res: dict) -> list[tuple[str, str, str]]:
    """(claim, holds / does not hold, the numbers): the paper's claims and our goals, our CVAEs' goals, the budget."""
    return paper_claims(res) + cvae_goals(res) + budget_claims(res)


def paper_claims(res: dict) -> list[tuple[str, str, str]]:
    """(claim, holds / does not hold, the numbers) for each claim of the paper and our goals for its models."""
    out = []
    ev = res.get("evaluation", {}).get("tables", {})
    ref, cond = ev.get("test_recorded"), ev.get("test_conditional_mean")
    m = {k: e for k, e in res["models"].items() if "mse" in e["test"] and e["family"] in TABLES}  # the paper's models
    point = {k: e["test"].get("mean_of_samples", e["test"]) for k, e in m.items()}  # a CVAE predicts by its samples' mean

    def beats(keys):
        """Whether every model's interval of MSE / mean pose lies below 1, and those figures."""
        return all(point[k]["over_mean_pose_ci"][1] < 1 for k in keys), ", ".join(
            f"{k}{' (mean of samples)' if point[k] is not m[k]['test'] else ''} {_interval(point[k], 'over_mean_pose')}"
            for k in keys)

    for role, claim in (("speaker", "Every speaker model beats the mean pose on held-out utterances (section 7)"),
                        ("listener", "The listener's head motion is predicted from the speaker's speech (abstract): "
                                     "every listener model beats the mean pose")):
        keys = [k for k, e in m.items() if e["role"] == role]
        if keys:
            ok, figs = beats(keys)
            out.append((claim, verdict_of(ok), figs + " (MSE / mean pose)"))
    sb = [k for k in ("blstm/speaker_A", "blstm/speaker_B") if k in m]
    for over, what in (("over_floor", "the floor"),
                       ("over_floor_blind_to_bob_side", "the floor blind to the yaw bob's side")):
        have = [k for k in sb if over in m[k]["test"]]
        if have:
            out.append((f"Speaker BLSTM test MSE at most 1.1 times {what}", verdict_of(all(m[k]["test"][over] <= 1.1
                        for k in have)), ", ".join(f"{k} {_interval(m[k]['test'], over)}" for k in have) + " (MSE / floor)"))
    parts = {k: m[k]["test"]["over_floor_by_part"]["after it"] for k in sb
             if "after it" in m[k]["test"].get("over_floor_by_part", {})}
    for over, what in (("over_floor", "after the first window"),
                       ("over_floor_blind_to_bob_side", "after the first window and blind to the yaw bob's side")):
        have = {k: p for k, p in parts.items() if over in p}
        if have:
            out.append((f"Speaker BLSTM test MSE at most 1.1 times the floor {what}",
                        verdict_of(all(p[over] <= 1.1 for p in have.values())),
                        ", ".join(f"{k} {_interval(p, over)}" for k, p in have.items()) + " (MSE / floor)"))
    if all(k in m for k in ("blstm/speaker_A", "blstm/speaker_B", "blstm/speaker_AB")) and all(
            "mse" in m[f"blstm/{s}"]["test"]["groups"].get(s, {}) and "mse" in m["blstm/speaker_AB"]["test"]["groups"].get(s, {})
            for s in ("speaker_A", "speaker_B")):
        single = sum(m[f"blstm/{s}"]["test"]["groups"][s]["mse"] for s in ("speaker_A", "speaker_B"))
        comb = sum(m["blstm/speaker_AB"]["test"]["groups"][s]["mse"] for s in ("speaker_A", "speaker_B"))
        out.append(("A BLSTM works better for a single actor than for both (section 4.1)", verdict_of(single < comb),
                    f"summed speaker test MSE: single-actor models {single:.3f}, combined model {comb:.3f}"))
    blstm = family_table(res, "blstm")
    blind = ev.get("test_conditional_mean_blind_to_bob_side")
    for mean, what in ((cond, "the conditional mean's (our goal)"), (blind, "the conditional mean's blind to the yaw bob's side")):
        if blstm and mean:
            sp = stats.as_array(blstm)[:2] / stats.as_array(mean)[:2]  # (2 speaker groups, 2 deltas, 3 axes)
            n_ok = sampling.cells_within(sp)
            out.append((f"The speaker BLSTM's delta statistics within 25% of {what} in at least 8 of 12 cells",
                        verdict_of(n_ok >= 8), f"{n_ok} of 12 cells; ratios (speaker_A then speaker_B, delta 1 then 2, "
                                               "x y z) " + " ".join(f"{v:.2f}" for v in sp.ravel())))
    if ref:
        fams = {f: family_table(res, f) for f in TABLES}
        for f, t in fams.items():
            if t is not None:
                r = stats.ratio_table(t, ref)
                out.append((f"{TABLES[f][1]}: predictions a little smoother than the recorded motion (section 7)",
                            verdict_of(stats.SMOOTHER[0] <= np.median(r) < stats.SMOOTHER[1]),
                            f"median ratio to the recorded test utterances {np.median(r):.2f}; "
                            f"{int((r < 1).sum())} of 24 cells below 1; range {r.min():.2f}-{r.max():.2f}"))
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
    return out


def cvae_goal_rows(res: dict) -> dict[str, list[tuple[str, str, str]]]:
    """Our goals for the samples of each CVAE (the paper's, ours with its AR(1) prior, ours with its speech prior)
    against the generator's true alternatives: name -> [(goal, verdict, numbers)], where the evaluation has them.

    A role whose model is missing leaves its goals "not measured", with the other role's figures."""
    out = {}
    tables = res.get("evaluation", {}).get("tables", {})
    summary = res.get("evaluation", {}).get("summary", {})
    true = tables.get("test_true_alternative")
    roles = ("speaker", "listener")
    if not true or not all("true alternative" in summary.get(r, {}) for r in roles):
        return out
    for family, row, name in SAMPLERS:
        have = [r for r in roles if f"{family}/{r}_AB" in res["models"] and (row is None or row in summary[r])]
        if not have:
            continue

        def verdict(ok: bool) -> str:
            return verdict_of(ok) if len(have) == len(roles) else \
                f"not measured (no {' or '.join(sorted(set(roles) - set(have)))} model)"
        ratios = {g: np.array([res["models"][f"{family}/{PAPER_SETUPS[family][g]}"]["test"]["groups"][g]["table"][d]
                               for d in ("delta1", "delta2")]) / np.array([true[g]["delta1"], true[g]["delta2"]])
                  for g in stats.GROUPS if g.split("_")[0] in have}  # group -> (2 deltas, 3 axes) sample / true
        r = np.stack(list(ratios.values()))
        n_ok = sampling.cells_within(r)
        goals = [("delta statistics within 25% of the true alternatives' in at least 16 of 24 cells", verdict(n_ok >= 16),
                  f"{n_ok} of {r.size} cells, median ratio {np.median(r):.2f}" + replicate_note(res, family, have))]
        speed = {role: (summary[role][row]["speed deg/s"]["value"] if row else model_speed(res, family, f"{role}_AB"))
                 / summary[role]["true alternative"]["speed deg/s"]["value"] for role in have}
        goals.append(("speed within 25% of the truth's", verdict(all(abs(v - 1) <= 0.25 for v in speed.values())),
                      ", ".join(f"{k} {v:.2f}" for k, v in speed.items())))
        if row is not None:
            spread = {role: summary[role][row]["spread / true"]["value"] for role in have}
            goals.append(("spread across samples 0.75-1.33 of the true spread",
                          verdict(all(0.75 <= v <= 1.33 for v in spread.values())),
                          ", ".join(f"{k} {v:.2f}" for k, v in spread.items())))
            mean = {f"{role}_AB": res["models"][f"{family}/{role}_AB"]["test"]["mean_of_samples"]["mse"]
                    / res["models"][f"blstm/{role}_AB"]["test"]["mse"] for role in have}
            n = res["models"][f"{family}/{have[0]}_AB"]["test"]["mean_of_samples"]["n_samples"]
            goals.append((f"the mean of {n} samples within 1.15 times the combined BLSTM's MSE",
                          verdict(all(v <= 1.15 for v in mean.values())),
                          ", ".join(f"{k} {v:.2f}" for k, v in mean.items())))
        out[name] = goals
    return out


def cvae_goals(res: dict) -> list[tuple[str, str, str]]:
    """`cvae_goal_rows` as claims: ("<model>: <goal>", verdict, numbers)."""
    return [(f"{name[0].upper()}{name[1:]}: {goal}", v, n) for name, goals in cvae_goal_rows(res).items()
            for goal, v, n in goals]


def replicate_note(res: dict, family: str, have: list[str]) -> str:
    """The cell count for sample j against true alternative j over every replicate j, and two true draws' count."""
    true = res["evaluation"]["tables"].get("test_true_alternative_replicates", {})
    groups = [g for g in stats.GROUPS if g.split("_")[0] in have]
    mine = {g: res["models"][f"{family}/{PAPER_SETUPS[family][g]}"]["test"]["groups"][g].get("replicate_tables")
            for g in groups}
    if not all(mine.values()) or not all(g in true for g in groups):
        return ""  # no replicate tables recorded
    true = {g: true[g] for g in groups}
    counts, ceiling = sampling.replicate_counts(mine, true), sampling.ceiling_counts(true)
    n = len(counts)
    return (f"; sample j against true alternative j over {n} replicates: {min(counts)}-{max(counts)} cells (median "
            f"{np.median(counts):g}, at least 16 in {sum(c >= 16 for c in counts)}); true against true "
            f"{min(ceiling)}-{max(ceiling)}")


def model_speed(res: dict, family: str, setup: str) -> float:
    """A model's mean speed in deg/s over its test utterances, from its groups (one sample per utterance)."""
    groups = [g for g in res["models"][f"{family}/{setup}"]["test"]["groups"].values() if "speed_deg_s" in g]
    return sum(g["speed_deg_s"] * g["n_test"] for g in groups) / sum(g["n_test"] for g in groups)


def training_minutes(e: dict) -> float:
    """A model's training time in minutes: its epochs' times summed over every run of `headpose paper` that trained it."""
    return e["train_seconds"] / 60


def budget_claims(res: dict) -> list[tuple[str, str, str]]:
    """Every model of Tables 2-4 within BUDGET_MIN minutes of training on two CPU cores; and ours held to the same."""
    out = []
    for name, keep in (("Every model of Tables 2-4 (with the combined BLSTMs) trains within", lambda f: f in TABLES),
                       ("Our additions (notebooks 09 and 10) train within", lambda f: f not in TABLES)):
        mins = {k: training_minutes(e) for k, e in res["models"].items() if keep(e["family"])}
        if not mins:
            continue
        over = {k: v for k, v in mins.items() if v > BUDGET_MIN}
        longest = max(mins, key=mins.get)
        out.append((f"{name} {BUDGET_MIN} minutes on two CPU cores", verdict_of(not over),
                    ("over it: " + ", ".join(f"{k} {v:.1f} min" for k, v in sorted(over.items(), key=lambda kv: -kv[1]))
                     if over else f"the longest {longest} {mins[longest]:.1f} min") + f"; {len(mins)} models"))
    return out


def lookahead_curve(res: dict) -> dict:
    """Notebook 10's curve from the scored causal models: each one's test MSE against the mean pose, the floor and
    the offline BLSTM of the same setup, by setup and look-ahead L (frames, as strings)."""
    out = {}
    for key, e in res.get("models", {}).items():
        if not e["family"].startswith("causal_L") or "mse" not in e["test"]:
            continue
        t, b = e["test"], res["models"].get(f"blstm/{e['setup']}")
        row = {"mse": t["mse"], "mse_ci": t["mse_ci"], "over_mean_pose": t["over_mean_pose"],
               "over_floor": t.get("over_floor"), "epochs": e["epochs"], "train_seconds": e["train_seconds"]}
        if b and "mse" in b["test"]:
            row["over_blstm"] = t["mse"] / b["test"]["mse"]
            row["over_blstm_ci"] = paired_ratio_ci(t, b["test"])
        out.setdefault(e["setup"], {})[str(int(e["family"][len("causal_L"):]))] = row
    return out


def paired_ratio_ci(num: dict, den: dict, n_boot: int = 1000) -> list[float] | None:
    """95% interval of one model's test MSE over another's, their shared test utterances drawn together (None
    where either was scored without its per-utterance errors)."""
    a, b = num.get("per_utterance"), den.get("per_utterance")
    if not a or not b:
        return None
    at, bt = dict(zip(a["ids"], a["sq"])), dict(zip(b["ids"], b["sq"]))
    shared = [u for u in a["ids"] if u in bt]
    if len(shared) < 2:
        return None
    return metrics.bootstrap_ratio([at[u] for u in shared], [bt[u] for u in shared], n_boot)


def lookahead_text(curve: dict) -> str:
    """The look-ahead curve as a plain-text table: test MSE over the mean pose, the floor and the offline BLSTM."""
    if not curve:
        return "no paper-scale causal models yet: `make paper` trains them"
    lines = [f"{'setup':<12} {'L':>3} {'ms':>4} {'test MSE [95%]':>22} {'/ mean pose':>12} {'/ floor':>8} "
             f"{'/ BLSTM [95%, paired]':>22}"]
    for setup, by_l in curve.items():
        for L, r in sorted(by_l.items(), key=lambda kv: int(kv[0])):
            fl, ob = r.get("over_floor"), over_blstm_cell(r)
            lines.append(f"{setup:<12} {L:>3} {int(L) * 1001 / 60:>4.0f} {r['mse']:>9.3f} [{r['mse_ci'][0]:.3f}, "
                         f"{r['mse_ci'][1]:.3f}] {r['over_mean_pose']:>12.2f} {'-' if fl is None else f'{fl:.2f}':>8} "
                         f"{ob:>22}")
    return "\n".join(lines)


def over_blstm_cell(row: dict) -> str:
    """A causal model's test MSE over the offline BLSTM's, with its paired interval where it has one."""
    ob, ci = row.get("over_blstm"), row.get("over_blstm_ci")
    if ob is None:
        return "-"
    return f"{ob:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "")


def is_older(entry: dict) -> bool:
    """Whether a model was trained by other training code than the checkout's (`make paper` would train it again)."""
    return not same_training(entry["code_fingerprint"], code_fingerprint(family_code(entry["family"])))


def scale_summary(res: dict, family: str) -> str:
    """The paper-scale results of one family as text, beside the notebooks' CI-size numbers; `*` marks older code."""
    rows = [(k, e) for k, e in res.get("models", {}).items() if e["family"] == family and "mse" in e["test"]]
    if not rows:
        return f"no paper-scale results for {family} yet: `make paper` writes them to results/paper/"
    lines = [f"paper scale ({family}, results/paper/results.json): test MSE [95%], MSE / mean pose, MSE / floor",
             f"{'setup':<14} {'epochs':>6} {'MSE':>22} {'/ mean pose':>12} {'/ floor':>8}"]
    older = False
    for k, e in rows:
        t, mark = e["test"], "*" if is_older(e) else ""
        older |= bool(mark)
        lines.append(f"{e['setup'] + mark:<14} {e['epochs']:>6} {t['mse']:>9.3f} [{t['mse_ci'][0]:.3f}, {t['mse_ci'][1]:.3f}]"
                     f" {t['over_mean_pose']:>12.2f} {t.get('over_floor', float('nan')):>8.2f}")
        if "mean_of_samples" in t:  # one sample is a draw; the mean of the samples is the prediction under MSE
            ms = t["mean_of_samples"]
            lines.append(f"{'  mean of ' + str(ms['n_samples']):<14} {'':>6} {ms['mse']:>9.3f} [{ms['mse_ci'][0]:.3f}, "
                         f"{ms['mse_ci'][1]:.3f}] {ms['over_mean_pose']:>12.2f} {ms.get('over_floor', float('nan')):>8.2f}")
    if older:
        lines.append("* trained by other training code than this checkout's: `make paper` trains it again")
    table = family_table(res, family)
    ref = res.get("evaluation", {}).get("tables", {}).get("test_recorded")
    if table and ref:
        lines.append(f"delta statistics / recorded test utterances: median {np.median(stats.ratio_table(table, ref)):.2f}")
    return "\n".join(lines)


# ---------------------------------------------------------------- notebook 08's tables of the paper-scale record

A_LITTLE = 0.75  # "a little smoother" (section 7): the median ratio to the recorded deltas in [A_LITTLE, 1)


def _span(values) -> str:
    """A range of figures, two decimals ("0.56-0.90", or one figure)."""
    lo, hi = min(values), max(values)
    return f"{lo:.2f}" if f"{lo:.2f}" == f"{hi:.2f}" else f"{lo:.2f}-{hi:.2f}"


def claim_table(res: dict) -> list[dict]:
    """The paper's claims, each with its section, its verdict by the stated criterion, and the figure behind it.

    Each claim is a dict: claim, section, verdict ("holds" / "does not hold"), figure (short) and criterion.
    A claim of a difference holds only where the difference is larger than its uncertainty:
    - beats the mean pose: every model's 95% interval of MSE / mean pose lies below 1 (a CVAE by the mean of its
      samples, its prediction under MSE);
    - single actor better than both: the single-actor speaker BLSTMs' summed MSE is below the combined one's by
      more than the half-width of the combined model's 95% interval (the record keeps no per-utterance errors,
      so the two cannot be paired: the test is conservative);
    - a little smoother: the median ratio of the table's cells to the recorded test utterances' lies in
      [A_LITTLE, 1): below 1 is smoother, below A_LITTLE much smoother than "a little" (the figure gives the
      paper's own median, its table over its Table 1, beside ours);
    - smoother still with the combined listener: the listeners' median ratio is below the speakers' by more than
      any of the generator's own replicates shows (true alternative j against the recording, for every j): a
      difference inside the truth's spread is one that draws of the same motion make by chance;
    - the CVAE closest to the corpus: the smallest mean |log ratio| to the recorded deltas of the three tables.
    """
    out = []
    ev = res.get("evaluation", {}).get("tables", {})
    ref, reps = ev.get("test_recorded"), ev.get("test_true_alternative_replicates")
    m = {k: e for k, e in res.get("models", {}).items() if "mse" in e["test"] and e["family"] in TABLES}
    point = {k: e["test"].get("mean_of_samples", e["test"]) for k, e in m.items()}
    for role, claim, section in (("speaker", "speech predicts the speaker's head", "7"),
                                 ("listener", "speech predicts the listener's head", "abstract")):
        keys = [k for k, e in m.items() if e["role"] == role]
        if keys:
            worst = max(keys, key=lambda k: point[k]["over_mean_pose_ci"][1])
            out.append({"claim": claim, "section": section,
                        "verdict": verdict_of(all(point[k]["over_mean_pose_ci"][1] < 1 for k in keys)),
                        "figure": f"MSE / mean pose {_span([point[k]['over_mean_pose'] for k in keys])}; "
                                  f"the highest upper bound {point[worst]['over_mean_pose_ci'][1]:.2f} ({worst})",
                        "criterion": "every model's 95% interval below 1"})
    sp = ("speaker_A", "speaker_B")
    if all(f"blstm/{s}" in m for s in sp) and "blstm/speaker_AB" in m and all(
            "mse" in m["blstm/speaker_AB"]["test"]["groups"].get(s, {}) for s in sp):
        single = sum(m[f"blstm/{s}"]["test"]["mse"] for s in sp)
        comb_t = m["blstm/speaker_AB"]["test"]
        comb = sum(comb_t["groups"][s]["mse"] for s in sp)
        half = (comb_t["mse_ci"][1] - comb_t["mse_ci"][0]) / 2 / comb_t["mse"]  # relative half-width
        out.append({"claim": "one actor's BLSTM beats both actors'", "section": "4.1",
                    "verdict": verdict_of(single / comb < 1 - half),
                    "figure": f"summed MSE single / combined {single / comb:.3f} (interval +-{half:.3f})",
                    "criterion": "lower by more than the combined model's interval"})
    fams = {f: family_table(res, f) for f in TABLES} if ref else {}
    for f, t in fams.items():
        if t is not None:
            r = stats.ratio_table(t, ref)
            papers = paper_median_ratio(TABLES[f][0])
            out.append({"claim": f"{TABLES[f][1]} a little smoother than recorded", "section": "7",
                        "verdict": verdict_of(A_LITTLE <= np.median(r) < 1),
                        "figure": f"median ratio {np.median(r):.2f} (the paper's own {papers:.2f}), "
                                  f"{int((r < 1).sum())} of {r.size} cells below 1",
                        "criterion": f"median ratio in [{A_LITTLE}, 1)"})
    if fams.get("prior_motion") is not None and reps:
        r = stats.ratio_table(fams["prior_motion"], ref)
        diff = float(np.median(r[2:]) - np.median(r[:2]))
        truth = replicate_role_differences(reps, ref)
        out.append({"claim": "prior motion smoother still for listeners", "section": "7.2",
                    "verdict": verdict_of(diff < min(truth)),
                    "figure": f"listeners - speakers {diff:+.3f}; the truth's draws {min(truth):+.3f} to {max(truth):+.3f}",
                    "criterion": "below every difference the truth's replicates show"})
    if fams and all(t is not None for t in fams.values()):
        d = {f: mean_abs_log(t, ref) for f, t in fams.items()}
        out.append({"claim": "the CVAE closest to the recorded deltas", "section": "7.3",
                    "verdict": verdict_of(min(d, key=d.get) == "cvae"),
                    "figure": "mean |log ratio| " + ", ".join(f"{f} {v:.2f}" for f, v in d.items()),
                    "criterion": "the smallest of the three"})
    return out


def paper_median_ratio(key: str) -> float:
    """The median ratio of the paper's own Table 2, 3 or 4 (its key in core/paper_tables.json) to its Table 1."""
    from headpose_lib.core.published import load_paper_tables
    tables = load_paper_tables()
    return float(np.nanmedian(stats.ratio_table(tables[key], tables["table1_corpus"])))


def replicate_role_differences(replicates: dict, reference: dict) -> list[float]:
    """For each replicate j of the true alternative: its listeners' median ratio to the reference table minus its
    speakers' (the role difference that draws of the truth show by chance)."""
    n = min(len(v) for v in replicates.values())
    ref = stats.as_array(reference)  # (4, 2, 3)
    out = []
    for j in range(n):
        r = stats.as_array({g: {"delta1": replicates[g][j][0], "delta2": replicates[g][j][1]}
                            for g in stats.GROUPS}) / ref
        out.append(float(np.median(r[2:]) - np.median(r[:2])))
    return out


def format_claims(rows: list[dict], scale: str = "the paper's scale") -> str:
    """`claim_table` as a small text table: section, claim, verdict at the scale; the figures follow, one a line."""
    if not rows:
        return f"no results at {scale} yet"
    w = max(len(r["claim"]) for r in rows)
    lines = [f"{'section':<9} {'claim':<{w}}  verdict at {scale}"]
    lines += [f"{r['section']:<9} {r['claim']:<{w}}  {r['verdict']}" for r in rows]
    return "\n".join(lines)


def format_claim_figures(rows: list[dict], criteria: bool = False) -> str:
    """The figure behind each claim of `claim_table`, one claim a line, numbered; with the criteria if asked."""
    return "\n".join(f"{i + 1}. {r['figure']}" + (f"; criterion: {r['criterion']}" if criteria else "")
                     for i, r in enumerate(rows))


FLOOR_COLUMNS = {"all": ("over_floor", None), "blind to bob's side": ("over_floor_blind_to_bob_side", None),
                 "after 1st window": ("over_floor", "after it"),
                 "both": ("over_floor_blind_to_bob_side", "after it")}


def floor_table(res: dict, keys=("blstm/speaker_A", "blstm/speaker_B")) -> str:
    """The speaker BLSTMs' test MSE over the floor [95%]: everywhere, blind to the yaw bob's side, after each
    utterance's first window, and both (what a window model can know)."""
    have = [k for k in keys if "over_floor" in res.get("models", {}).get(k, {}).get("test", {})]
    if not have:
        return "no paper-scale BLSTMs scored against the floor yet"
    cells = {}
    for k in have:
        t = res["models"][k]["test"]
        for col, (key, part) in FLOOR_COLUMNS.items():
            src = t.get("over_floor_by_part", {}).get(part, {}) if part else t
            cells[(k, col)] = (f"{src[key]:.2f} [{src[key + '_ci'][0]:.2f}, {src[key + '_ci'][1]:.2f}]"
                               if key in src else "-")
    w = [max(len(c), *(len(cells[(k, c)]) for k in have)) + 2 for c in FLOOR_COLUMNS]
    lines = [f"{'MSE / floor':<17}" + "".join(f"{c:>{x}}" for c, x in zip(FLOOR_COLUMNS, w))]
    lines += [f"{k:<17}" + "".join(f"{cells[(k, c)]:>{x}}" for c, x in zip(FLOOR_COLUMNS, w)) for k in have]
    return "\n".join(lines)


def sampler_table(res: dict) -> str:
    """The samples of each CVAE against the generator's true alternatives at the paper's scale: Table 4's cells
    within 25% of the truth's (one draw, and the range over the replicates), and per role the speed and the spread
    over the truth's and the mean of the samples' MSE over the combined BLSTM's."""
    tables = res.get("evaluation", {}).get("tables", {})
    summary = res.get("evaluation", {}).get("summary", {})
    true, roles = tables.get("test_true_alternative"), ("speaker", "listener")
    if not true or not all("true alternative" in summary.get(r, {}) for r in roles):
        return "no paper-scale evaluation against the true alternatives yet"
    lines = [f"{'':<30}{'cells':>7}{'replicates':>12}{'speed':>12}{'spread':>12}{'mean / BLSTM':>14}",
             f"{'':<30}{'(of 24)':>7}{'(range)':>12}{'(sp, li)':>12}{'(sp, li)':>12}{'(sp, li)':>14}"]
    for family, row, name in SAMPLERS:
        if not all(f"{family}/{r}_AB" in res["models"] and (row is None or row in summary[r]) for r in roles):
            continue
        r = np.stack([np.array([res["models"][f"{family}/{PAPER_SETUPS[family][g]}"]["test"]["groups"][g]["table"][d]
                                for d in ("delta1", "delta2")]) / np.array([true[g]["delta1"], true[g]["delta2"]])
                      for g in stats.GROUPS])
        reps = replicate_note(res, family, list(roles))
        counts = sampling.replicate_counts(
            {g: res["models"][f"{family}/{PAPER_SETUPS[family][g]}"]["test"]["groups"][g]["replicate_tables"]
             for g in stats.GROUPS}, {g: tables["test_true_alternative_replicates"][g] for g in stats.GROUPS}) if reps else []
        speed = [(summary[ro][row]["speed deg/s"]["value"] if row else model_speed(res, family, f"{ro}_AB"))
                 / summary[ro]["true alternative"]["speed deg/s"]["value"] for ro in roles]
        spread = [summary[ro][row]["spread / true"]["value"] for ro in roles] if row else None
        mean = [res["models"][f"{family}/{ro}_AB"]["test"]["mean_of_samples"]["mse"]
                / res["models"][f"blstm/{ro}_AB"]["test"]["mse"] for ro in roles] if row else None
        pair = (lambda v: "-" if v is None else f"{v[0]:.2f}, {v[1]:.2f}")  # noqa: E731
        lines.append(f"{name:<30}{sampling.cells_within(r):>7}{(f'{min(counts)}-{max(counts)}' if counts else '-'):>12}"
                     f"{pair(speed):>12}{pair(spread):>12}{pair(mean):>14}")
    return "\n".join(lines)
