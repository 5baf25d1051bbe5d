"""results/paper/REPORT.md and its figures, written from results.json and notes/ alone: a short reading, our tables
beside the paper's, and the paper's claims one by one.

The findings in words live in results/paper/notes/, one Markdown file per topic; the report opens with the first
paragraph of each and links to the rest. Every number of the tables and the claims comes from results.json
(`evaluation.record` reads it), so `headpose paper --report-only` writes the same report again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from headpose_lib.core.atomic import atomic_path, write_text
from headpose_lib.core.conventions import AXES
from headpose_lib.core.paths import relative
from headpose_lib.core.published import load_paper_tables
from headpose_lib.corpus import stats
from headpose_lib.evaluation import record
from headpose_lib.evaluation.record import TABLES, family_table

# the notes whose first paragraph the reading quotes, in its order; the other notes are listed by title after them
READING = ("speaker_floor", "speaker_deltas", "speech_prior", "sizes")
HEADINGS = {"blstm": "BLSTM", "prior_motion": "prior motion", "cvae": "CVAE", "speech_prior": "our CVAE"}  # delta table
SUMMARY_METRICS = ("MSE / floor", "mismatch / MSE", "speed deg/s", "stats |log|", "spread / true", "coupling",
                   "P-FD", "SID", "rPCC")  # the last three: the field's metrics (`evaluation.field`)


def first_paragraph(text: str) -> tuple[str, str]:
    """A note's title and its first paragraph, on one line."""
    blocks = [b.strip() for b in text.strip().split("\n\n")]
    title = blocks[0].lstrip("# ").strip() if blocks[0].startswith("#") else ""
    body = blocks[1] if title else blocks[0]
    return title, " ".join(body.split())


def reading(out: Path) -> list[str]:
    """The first paragraph of the reading's notes of out/notes/, each with a link to the whole note, then the others."""
    folder = out / "notes"
    quoted = [n for n in READING if (folder / f"{n}.md").is_file()]
    others = sorted(p.stem for p in folder.glob("*.md") if p.stem not in READING)
    if not quoted and not others:
        return []
    lines = ["## Reading", ""]
    for n in quoted:
        title, body = first_paragraph((folder / f"{n}.md").read_text())
        lines += [f"**{title}.** {body} ([notes/{n}.md](notes/{n}.md))", ""]
    if others:
        lines += ["More in notes/: " + "; ".join(f"[{first_paragraph((folder / f'{n}.md').read_text())[0]}]"
                                               f"(notes/{n}.md)" for n in others) + ".", ""]
    return lines


def cell(text: str) -> str:
    """Text for a Markdown table's cell: its own bars escaped."""
    return text.replace("|", "\\|")


def interval(t: dict, key: str, digits: int = 2) -> str:
    """A figure and its 95% interval."""
    lo, hi = t[key + "_ci"]
    return f"{t[key]:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def mse_cells(t: dict) -> str:
    """The cells test MSE [95%] | / floor [95%] of one scored prediction."""
    return f"{interval(t, 'mse', 3)} | {interval(t, 'over_floor') if 'over_floor' in t else '-'}"


def models_table(res: dict) -> list[str]:
    """Every model of Tables 2-4 and our CVAEs: its training and its test MSE (the causal models have their own table).

    A CVAE's MSE is that of one sample, a draw; the mean of its samples, its prediction under MSE, has a column of its own."""
    lines = ["## Models", "",
             "| model | epochs | training (min) | test MSE [95%] | / floor [95%] | mean of samples / floor "
             "achievable [95%] |", "|---|---|---|---|---|---|"]
    for k, e in res["models"].items():
        if e["family"].startswith("causal_L"):
            continue
        t = e["test"]
        if "mse" not in t:
            lines.append(f"| {k} | {e['epochs']} | {record.training_minutes(e):.1f} | no test utterances | - | - |")
            continue
        ms = t.get("mean_of_samples", {})
        lines.append(f"| {k} | {e['epochs']} | {record.training_minutes(e):.1f} | {mse_cells(t)} | "
                     f"{interval(ms, 'over_floor') if 'over_floor' in ms else '-'} |")
    settings = {k: v for e in res["models"].values() for k, v in e["settings"].items()}  # each model's own fields too
    if settings:
        lines += ["", "Settings: " + ", ".join(f"{k} = {v}" for k, v in settings.items()) + "."]
    return lines + [""]


def xyz(a) -> str:
    """Three ratios of the axes, two decimals."""
    return " ".join(f"{v:.2f}" for v in a)


def delta_table(res: dict) -> list[str]:
    """Tables 2-4 as ratios to the recorded motion, ours beside the paper's (each cell: x y z)."""
    tables = res.get("evaluation", {}).get("tables", {})
    ref = tables.get("test_recorded")
    if not ref:
        return []
    paper = load_paper_tables()
    cols = []  # (heading, (4, 2, 3) ratios)
    for f, heading in HEADINGS.items():
        ours = family_table(res, f)
        if ours:
            cols.append((heading, stats.ratio_table(ours, ref)))
        if f in TABLES:
            cols.append((f"paper's {heading}", stats.ratio_table(paper[TABLES[f][0]], paper["table1_corpus"])))
    if tables.get("test_conditional_mean"):
        cols.append(("conditional mean", stats.ratio_table(tables["test_conditional_mean"], ref)))
    lines = ["## Tables 2-4 beside the paper's", "",
             f"Delta statistics over the recorded motion's ({' '.join(AXES)} in each cell; 1 moves as the recording "
             "does, below 1 is smoother): ours over the recorded test utterances, the paper's over its Table 1, and "
             "the generator's conditional mean, the best MSE predictor. `delta_ratios.png` draws them.", "",
             "| group | delta | " + " | ".join(c for c, _ in cols) + " |", "|---|---|" + "---|" * len(cols)]
    for gi, g in enumerate(stats.GROUPS):
        for di in range(2):
            lines.append(f"| {g} | {di + 1} | " + " | ".join(xyz(r[gi, di]) for _, r in cols) + " |")
    return lines + [""]


def summary_cell(v: dict) -> str:
    """A summary figure, two decimals; "no motion" for the infinite figure of a still prediction."""
    return "no motion" if not np.isfinite(v["value"]) else f"{v['value']:.2f}"


def summary_tables(summary: dict) -> list[str]:
    """Notebook 08's summary at this scale, a table per role (values; their intervals are in results.json)."""
    lines = []
    for role, rows in summary.items():
        cols = [m for m in SUMMARY_METRICS if any(m in r for r in rows.values())]
        lines += [f"## Notebook 08's summary, {role}s", "", "| row | " + " | ".join(cell(c) for c in cols) + " |",
                  "|---|" + "---|" * len(cols)]
        for name, r in rows.items():
            lines.append(f"| {name} | " + " | ".join(summary_cell(r[m]) if m in r else "-" for m in cols) + " |")
        lines.append("")
    return lines


def claims_table(res: dict) -> list[str]:
    """The paper's claims and our goals for its models, then the training budget."""
    rows = record.paper_claims(res) + record.budget_claims(res)
    if not rows:
        return []
    return (["## The paper's claims at this scale", "", "| claim | at the paper's scale | numbers |", "|---|---|---|"]
            + [f"| {cell(c)} | {v} | {cell(n)} |" for c, v, n in rows] + [""])


def goals_table(res: dict) -> list[str]:
    """Our goals for each CVAE's samples against the generator's true alternatives, a row per CVAE."""
    rows = record.cvae_goal_rows(res)
    if not rows:
        return []
    goals = [g for g, _, _ in max(rows.values(), key=len)]
    lines = ["## The CVAEs' samples against the truth (our goals)", "", "| CVAE | " + " | ".join(goals) + " |",
             "|---|" + "---|" * len(goals)]
    for name, gs in rows.items():
        cells = {g: f"{v}: {n}" for g, v, n in gs}
        lines.append(f"| {name} | " + " | ".join(cells.get(g, "-") for g in goals) + " |")
    return lines + [""]


def live_table(curve: dict) -> list[str]:
    """Notebook 10's look-ahead curve (our addition): the causal models' test MSE by setup and look-ahead."""
    if not curve:
        return []
    lines = ["## A live head: causal models by look-ahead (notebook 10)", "",
             "A unidirectional LSTM predicts each frame once it has read L frames (16.7 ms each) past it; the offline "
             "BLSTM reads the whole utterance.", "",
             "| setup | L | test MSE [95%] | / floor | / offline BLSTM [95%, paired] |", "|---|---|---|---|---|"]
    for setup, by_l in curve.items():
        for L, r in sorted(by_l.items(), key=lambda kv: int(kv[0])):
            fl = f"{r['over_floor']:.2f}" if r.get("over_floor") is not None else "-"
            lines.append(f"| {setup} | {L} | {r['mse']:.3f} [{r['mse_ci'][0]:.3f}, {r['mse_ci'][1]:.3f}] | "
                         f"{fl} | {record.over_blstm_cell(r)} |")
    return lines + [""]


def write_report(res: dict, out: Path) -> Path:
    """REPORT.md and the figures beside it."""
    figs = [p for p in (figure_ratios(res, out / "delta_ratios.png"), figure_mse(res, out / "mse_over_floor.png")) if p]
    c = res["corpus"]
    splits = ", ".join(f"{n} {s}" for s, n in c["splits"].items())
    lines = ["# Results at the paper's scale", "",
             f"Written by `headpose paper` from results.json and notes/; corpus `{relative(c['path'])}` (fingerprint "
             f"{c['fingerprint'][:12]}; utterances: {splits}). Figures are on the test utterances, with 95% bootstrap "
             "intervals; MSE in normalised units.", ""]
    lines += reading(out)
    lines += models_table(res)
    lines += delta_table(res)
    lines += summary_tables(res.get("evaluation", {}).get("summary", {}))
    lines += claims_table(res)
    lines += goals_table(res)
    lines += live_table(res.get("live", {}))
    lines += [f"![{p.stem}]({p.name})" for p in figs] + [""]
    write_text(out / "REPORT.md", "\n".join(lines))
    return out / "REPORT.md"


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
    """Test MSE of every model over the floor, with the mean pose beside it."""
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
    ax.axhline(1, color="k", lw=1, ls="--", label="the floor (conditional mean)")
    ax.set_xticks(x, [k.replace("/", "\n") for k, _ in rows], fontsize=8)
    ax.set_ylabel("test MSE / best achievable")
    ax.set_title("Paper scale: test MSE over the best achievable error (95% bootstrap intervals over test utterances)")
    ax.legend(fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return path
