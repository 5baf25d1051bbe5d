"""`headpose paper --status`: where a paper-scale run stands, read from its results.json alone.

A run of every model takes many hours, and it is resumed model by model; this says, without loading the
corpus or training anything, which models have landed and still count (their settings, the corpus the record
names, and training code that trains as this checkout's does), how long they trained, how each scores on the
test split, and the look-ahead curve as far as its causal models have landed.
"""

from __future__ import annotations

from pathlib import Path

from headpose_lib.core.paths import relative
from headpose_lib.evaluation import record
from headpose_lib.experiment import paper_run


def _score(entry: dict | None) -> str:
    """A landed model's test MSE over the mean pose and over the floor."""
    t = (entry or {}).get("test", {})
    if "mse" not in t:
        return "-"
    fl = f", / floor {t['over_floor']:.3f}" if t.get("over_floor") is not None else ""
    return f"/ mean pose {t['over_mean_pose']:.3f}{fl}"


def status_text(out: Path, cfg: paper_run.PaperConfig = paper_run.PaperConfig()) -> str:
    """The run's state as plain text: a line per model, the totals, the evaluation and the look-ahead so far."""
    res = paper_run.load_results(out)
    corpus = res.get("corpus", {})
    fp = corpus.get("fingerprint")
    lines = [f"{relative(out / 'results.json')}: corpus {corpus.get('path', '(none yet)')}"
             + (f" (fingerprint {fp})" if fp else ""), "",
             f"{'model':<26} {'state':<20} {'epochs':>6} {'minutes':>8}  test MSE"]
    fps, current, states = paper_run.code_fingerprints(), {}, {}
    for family, setup in paper_run.MODELS + paper_run.OURS + paper_run.LIVE:
        key, e = f"{family}/{setup}", res["models"].get(f"{family}/{setup}")
        states[key] = paper_run.staleness(e, cfg, fp, paper_run.fingerprint_of(family, fps),
                                          paper_run.model_path(out, family, setup)) or "current"
        if states[key] == "current":
            current[key] = e
        epochs, minutes = (str(e["epochs"]), f"{e['train_seconds'] / 60:.1f}") if e else ("-", "-")
        lines.append(f"{key:<26} {states[key]:<20} {epochs:>6} {minutes:>8}  {_score(e)}")
    total, seconds = len(states), sum(e["train_seconds"] for e in current.values())
    paper_left = [f"{f}/{s}" for f, s in paper_run.MODELS if states[f"{f}/{s}"] != "current"]
    lines += ["", f"{len(current)} of {total} models current, trained for {seconds / 3600:.2f} h in all",
              f"evaluation and REPORT.md: written at commit {res['evaluated_at_commit']}" if "evaluation" in res
              else f"evaluation and REPORT.md: not yet ({len(paper_left)} of the paper's {len(paper_run.MODELS)} "
                   "models to go)",
              "", "the look-ahead curve so far, of the current models (each causal one beside its setup's offline BLSTM):",
              record.lookahead_text(record.lookahead_curve({"models": current}))]
    return "\n".join(lines)
