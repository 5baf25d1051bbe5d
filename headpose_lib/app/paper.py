"""`headpose paper` (`make paper`) on the command line: run, resume, commit, report again, or say where a run stands.

The run itself, its record and its scores are `headpose_lib/experiment/` (`paper_run`, `paper_scores`,
`paper_report`, `paper_status`); this module parses the options and, with `--commit`, commits the results
folder after each model lands.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from headpose_lib.core.paths import REPO_ROOT, relative
from headpose_lib.experiment.paper_run import RESULTS, rewrite_report, run
from headpose_lib.experiment.paper_status import status_text
from headpose_lib.training import distributed


def add_paper_parser(subparsers) -> None:
    """Register `headpose paper`."""
    p = subparsers.add_parser("paper", help="the paper's experiment at its scale: corpus, 11 models (our 2 CVAEs, 10 causal ones), results/paper/")
    p.add_argument("--corpus", type=Path, default=REPO_ROOT / "data" / "paper", help="paper corpus folder (made if missing)")
    p.add_argument("--out", type=Path, default=RESULTS, help="results folder")
    p.add_argument("--only", nargs="*", help="train only these models (family/setup or setup)")
    p.add_argument("--commit", action="store_true", help="git commit results/paper after each model lands")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-live", action="store_true", help="not notebook 10's causal models")
    p.add_argument("--status", action="store_true",
                   help="say which models have landed and still count, and the look-ahead curve so far; nothing is made")
    p.add_argument("--report-only", action="store_true",
                   help="write REPORT.md and its figures again from results.json, training and scoring nothing")
    p.add_argument("--jobs", type=int, default=1,
                   help="models trained at once on the CPU, each in its own process of one thread (default: 1, one "
                        "model on every thread; bench/bench_paper_jobs.py measures the two ways)")
    p.add_argument("--device", help="cpu, cuda or cuda:N (default: cuda if present, else cpu); under torchrun, "
                                    "cuda puts rank r on cuda:r")
    p.set_defaults(func=_paper)


def _commit_results(out: Path, what: str) -> None:
    """Commit the results folder alone, in the repository that holds it (other staged changes stay staged); the
    message names the folder as that repository does."""
    out = Path(out).resolve()
    top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=out, capture_output=True, text=True).stdout.strip()
    name = Path(os.path.relpath(out, top)).as_posix() if top else relative(out)
    subprocess.run(["git", "add", "--", str(out)], cwd=out, check=False)
    subprocess.run(["git", "commit", "-q", "-m", f"{name}: {what}", "--", str(out)], cwd=out, check=False)


def _paper(args) -> None:
    """headpose paper, on one process or on each of the processes torchrun starts (training/distributed.py)"""
    if args.status:
        print(status_text(args.out))
        return
    with distributed.session(args.device) as (rank, _):
        if rank == 0 or not args.report_only:
            _paper_process(args, lead=rank == 0)


def _paper_process(args, lead: bool) -> None:
    """headpose paper on this process; the lead (rank 0, or the only process) records, commits and reports."""
    hook = (lambda key, res: _commit_results(args.out, f"{key} at the paper's scale "
                                                       f"({res['models'][key]['train_seconds'] / 60:.0f} min)")) if args.commit else None
    if args.report_only:
        rewrite_report(args.out)
        if args.commit:
            _commit_results(args.out, "REPORT.md written again from results.json")
        print(f"{relative(args.out / 'REPORT.md')} written from {relative(args.out / 'results.json')}")
        return
    res = run(args.corpus, args.out, only=args.only, progress=not args.quiet, on_model=hook, live=not args.no_live,
              jobs=args.jobs)
    if not lead:
        return
    if args.commit and "evaluation" in res:
        _commit_results(args.out, "evaluation and REPORT.md")
    print(f"results in {relative(args.out / 'results.json')}" + (f" and {relative(args.out / 'REPORT.md')}"
                                                               if "evaluation" in res else ""))
