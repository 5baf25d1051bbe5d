"""How the cost of the pipeline grows with the corpus: the paper profile at 1, 2 and 4 times its sessions.

For each scale the study generates a seeded corpus (the paper profile, 12 utterances a session, with 1, 2 and 4
times its 300 sessions; every session is drawn from its own seed, so a larger corpus holds the smaller ones'
sessions) into a scratch folder and measures:
- the seconds of generating, preparing (`ensure_prepared`, `ensure_splits`) and caching the features
  (`ensure_features`) in this process, and the corpus's size on disk once they are written;
- the peak memory of building the training windows of one paper-scale setup (speaker_AB, n 129, k 9, hop 12),
  stacked (`WindowSet`) and lazy (`LazyWindowSet`), and of cutting every batch of one epoch from them (batch 128),
  each in its own subprocess of `bench/bench_window_memory.py --epoch` (the growth of peak resident memory);
  a stacked build whose peak, on the line through the smaller scales' peaks, would leave under --memory-margin
  of the memory available is not run, and that line's value is given, marked as estimated;
- the epoch time of the paper-scale speaker BLSTM (64 units, 2 layers, batch 128, bfloat16 autocast, which
  needs a CPU with AMX or AVX512-BF16) on lazy windows, by `protocol.train` in a fresh subprocess, on 1 process of 2 threads,
  on 1 process of 1 thread and on 2 processes of 1 thread each (`distributed.spawn`, gloo): the mean seconds of
  --timed batches after --warmup (on one process, fewer where they pass --max-timed-s), times the batches of an
  epoch, plus the validation's seconds per batch times its batches. On lazy windows the cost of a batch does not
  depend on the corpus's size; at 1x a whole epoch on 1 process of 1 thread checks the scaled figure.
From the table it estimates, on the line through the scales, what a --target-hours corpus costs, and a whole
paper protocol run from results/paper/'s training seconds. With --pause-paper the timed phases (generating,
preparing, features, epochs) pause (SIGSTOP) every `headpose paper` run (`python -m headpose_lib.app.cli
paper`) of the host and resume it (SIGCONT) as soon as each phase ends, whatever happens. Each corpus is deleted
once measured, and the scratch folder at the end. It writes results/cost_growth/ (results.json and REPORT.md;
--report-only writes REPORT.md again from results.json):

    OMP_NUM_THREADS=2 .venv/bin/python studies/cost_growth.py --pause-paper     # about 25 min on 2 cores
    OMP_NUM_THREADS=2 .venv/bin/python studies/cost_growth.py --sessions 3 --out build/cost_growth   # a trial
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from _common import out_dir, provenance, write

from headpose_lib.core import results
from headpose_lib.core.conventions import FPS
from headpose_lib.core.paths import REPO_ROOT, relative
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.features.store import ensure_features
from headpose_lib.models.blstm import BLSTM, BLSTMConfig
from headpose_lib.models.lazy_windows import LazyWindowSet
from headpose_lib.models.registry import SETUPS, setup_utterances
from headpose_lib.models.windows import WindowConfig, span_loss
from headpose_lib.synthetic.generator import PROFILES, generate
from headpose_lib.training import distributed
from headpose_lib.training.protocol import TrainConfig, train

SETUP = "speaker_AB"
WINDOW = WindowConfig(n_steps=129, span_k=9, hop=12)  # the paper run's (section 7; make paper's training hop)
HIDDEN, LAYERS, BATCH, VAL_BATCH = 64, 2, 128, 256     # the paper run's speaker BLSTM; cache.ensure_trained's val
PAPER_RUN = "headpose_lib.app.cli paper"               # what --pause-paper pauses, as `pgrep -f` matches it
GB = 1e9
RUNS = {"1 process, 2 threads": (1, 2), "1 process, 1 thread": (1, 1), "2 processes, 1 thread each": (2, 1)}
WHOLE = "1 process, 1 thread"  # the run whose whole epoch at 1x checks the scaled figure
MEMORY_BENCH = REPO_ROOT / "bench" / "bench_window_memory.py"


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; the defaults are the paper profile at 1, 2 and 4 times its sessions."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scales", type=int, nargs="+", default=[1, 2, 4], help="multiples of the profile's sessions")
    p.add_argument("--sessions", type=int, default=PROFILES["paper"].n_sessions,
                   help="sessions at scale 1 (the paper profile: 300)")
    p.add_argument("--seed", type=int, default=0, help="generator seed (make paper's: 0)")
    p.add_argument("--warmup", type=int, default=10, help="training batches before the timed ones")
    p.add_argument("--timed", type=int, default=60, help="training batches timed")
    p.add_argument("--val-timed", type=int, default=4, help="validation batches timed, after one")
    p.add_argument("--max-timed-s", type=float, default=60.0,
                   help="on one process, stop after this many seconds (once 8 batches ran; then the timed batches "
                        "are those after the warm-up, or after 2 if under 5 follow it)")
    p.add_argument("--memory-margin", type=float, default=4.0,
                   help="GB of available memory a stacked build must leave, by its extrapolated peak, to be run")
    p.add_argument("--target-hours", type=float, default=50.0, help="the corpus size to estimate the costs of")
    p.add_argument("--pause-paper", action="store_true", help="pause every `headpose paper` run in the timed phases")
    p.add_argument("--scratch", default=str(REPO_ROOT.parent / "scratch_cost"),
                   help="folder for the corpora, made here and deleted at the end (must not exist)")
    p.add_argument("--out", default=str(out_dir("cost_growth")))
    p.add_argument("--report-only", action="store_true", help="write REPORT.md again from --out's results.json")
    p.add_argument("--child-epoch", type=int, help=argparse.SUPPRESS)  # processes: one epoch run, printed as JSON
    p.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)  # of each of them
    p.add_argument("--corpus", help=argparse.SUPPRESS)
    p.add_argument("--whole", action="store_true", help=argparse.SUPPRESS)
    return p.parse_args(argv)


# ---- pausing the paper run ----------------------------------------------------------------------------------

def _ancestors() -> set[int]:
    """This process and the processes above it."""
    out, pid = set(), os.getpid()
    while pid > 1:
        out.add(pid)
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            break
    return out


def paper_runs() -> list[int]:
    """The processes whose command line holds PAPER_RUN, as `pgrep -f` finds them, outside this process's line."""
    mine, found = _ancestors(), []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) not in mine:
            try:
                line = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if PAPER_RUN in line:
                found.append(int(d.name))
    return sorted(found)


def state(pid: int) -> str:
    """The process's state letter (R, S, D, T, ...), or 'gone'."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "gone"


@contextlib.contextmanager
def paused(enabled: bool, log: list):
    """Stop every paper run inside the block and continue it on the way out, however the block ends."""
    pids = paper_runs() if enabled else []
    t0 = time.perf_counter()
    try:
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGSTOP)
        yield
    finally:
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
        if pids:
            log.append({"pids": pids, "seconds": round(time.perf_counter() - t0, 1),
                        "state_after": {str(p): state(p) for p in pids}})


def _exit_on(signum, frame):
    """A signal that would end the study ends it through its finally blocks (which resume a paused run)."""
    raise SystemExit(128 + signum)


# ---- one epoch run (a subprocess) ---------------------------------------------------------------------------

def clocked(batches, limit: int | None, stamps: list, cap: tuple | None = None):
    """The batches, at most `limit`, with the clock read as each is handed on and once at the end.

    cap: also stop once `cap` seconds have passed since the first batch and 8 were handed on.
    """
    for i, b in enumerate(batches):
        if limit is not None and i >= limit:
            break
        if cap is not None and i >= 8 and stamps[-1] - stamps[0] > cap:
            break
        stamps.append(time.perf_counter())
        yield b
    stamps.append(time.perf_counter())


def epoch_run(corpus: str, folder: str, limit: int | None, val_limit: int | None, cap: float | None) -> dict:
    """One epoch of the paper-scale speaker BLSTM on lazy windows, by protocol.train (on every rank; cap: one)."""
    distributed.prepare_first(corpus)
    prepared, store, split = ensure_prepared(corpus), ensure_features(corpus), ensure_splits(corpus)
    role = SETUPS[SETUP][0]
    sets = {name: LazyWindowSet.build(store, prepared, setup_utterances(split.of(name, role), SETUP), role, WINDOW)
            for name in ("train", "val")}
    torch.manual_seed(0)
    model = BLSTM(BLSTMConfig(n_hidden=HIDDEN, n_layers=LAYERS, span_k=WINDOW.span_k))
    stamps = {"train": [], "val": []}
    cfg = TrainConfig(max_epochs=1, seed=0, device="cpu", autocast="bf16")
    res = train(model, span_loss,
                lambda e: clocked(sets["train"].batches(BATCH, True, torch.Generator().manual_seed(e)), limit,
                                  stamps["train"], cap),
                lambda: clocked(sets["val"].batches(VAL_BATCH, False), val_limit, stamps["val"]),
                Path(folder), cfg, model.model_config(), progress=False)
    return {"stamps": stamps, "seconds": res.history[0]["seconds"], "threads": torch.get_num_threads(),
            "windows": {name: len(s) for name, s in sets.items()}}


def child_epoch(args) -> dict:
    """The epoch run on --child-epoch processes of --threads threads each (gloo among several)."""
    folder = tempfile.mkdtemp(prefix="epoch_", dir=Path(args.corpus).parent)
    limit = None if args.whole else args.warmup + args.timed
    val_limit = None if args.whole else 1 + args.val_timed
    if args.child_epoch == 1:  # the ranks of a group must all cut the same batches: no clock-based stop there
        torch.set_num_threads(args.threads)
        out = epoch_run(args.corpus, folder, limit, val_limit, None if args.whole else args.max_timed_s)
    else:
        out = distributed.spawn(args.child_epoch, epoch_run, args.corpus, folder, limit, val_limit, None,
                                threads=args.threads)[0]
    shutil.rmtree(folder, ignore_errors=True)
    return out


def per_batch(stamps: list, skip: int) -> tuple[float, float, int]:
    """Mean and median seconds per batch after `skip` (each a step and the next cut), and how many were timed.

    Where fewer than 5 batches follow `skip` (a run stopped by --max-timed-s), those after the first 2.
    """
    have = len(stamps) - 1  # batches handed on
    skip = skip if have - skip >= 5 else min(2, have - 1)
    steps = np.diff(stamps[skip:])
    return float(steps.mean()), float(np.median(steps)), len(steps)


def epoch_figures(out: dict, args) -> dict:
    """An epoch's seconds from a run of a few timed batches: training and validation, each scaled to its batches."""
    n_train, n_val = (math.ceil(out["windows"][s] / b) for s, b in (("train", BATCH), ("val", VAL_BATCH)))
    t_train, m_train, timed = per_batch(out["stamps"]["train"], args.warmup)
    t_val, _, val_timed = per_batch(out["stamps"]["val"], 1)
    return {"train_batches": n_train, "val_batches": n_val, "train_s_per_batch": t_train,
            "train_median_s_per_batch": m_train, "timed": timed, "val_s_per_batch": t_val, "val_timed": val_timed,
            "epoch_s": t_train * n_train + t_val * n_val, "threads": out["threads"]}


def run_child(cmd: list[str], env: dict | None = None) -> dict:
    """A subprocess that prints one JSON line last; its result."""
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if done.returncode:
        sys.stderr.write(done.stderr[-4000:])
        raise SystemExit(f"{' '.join(cmd[1:4])} ... failed with exit status {done.returncode}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def epoch_child(args, corpus: Path, processes: int, threads: int, whole: bool = False) -> dict:
    """One epoch run in a fresh subprocess, run again once if it fails (a gloo group's rare abort at its end)."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    cmd = [sys.executable, __file__, "--child-epoch", str(processes), "--threads", str(threads), "--corpus",
           str(corpus), "--warmup", str(args.warmup), "--timed", str(args.timed), "--val-timed", str(args.val_timed),
           "--max-timed-s", str(args.max_timed_s)] + (["--whole"] if whole else [])
    try:
        return {**run_child(cmd, env), "tries": 1}
    except SystemExit as e:
        print(f"   {e}: once more", flush=True)
        return {**run_child(cmd, env), "tries": 2}


# ---- the other measurements ----------------------------------------------------------------------------------

def available_gb() -> float:
    """MemAvailable of /proc/meminfo, in GB."""
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable:"):
            return int(line.split()[1]) * 1024 / GB
    raise SystemExit("no MemAvailable in /proc/meminfo")


def disk_bytes(folder: Path) -> dict:
    """Bytes on disk (allocated blocks) of a corpus, in all and by top folder."""
    out = {}
    for top in sorted(folder.iterdir()):
        paths = [top] if top.is_file() else [p for p in top.rglob("*") if p.is_file()]
        out[top.name] = sum(p.stat().st_blocks * 512 for p in paths)
    return {"total": sum(out.values()), "parts": out}


def hours(corpus: Path) -> float:
    """Hours of conversation of a corpus (corpus.json's sessions; each has one audio channel per actor)."""
    meta = json.loads((corpus / "corpus.json").read_text())
    return sum(s["n_frames"] for s in meta["sessions"]) / FPS / 3600


def memory_child(corpus: Path, way: str) -> dict:
    """bench_window_memory's measurement of one way, whole epoch, in its own subprocess."""
    return run_child([sys.executable, str(MEMORY_BENCH), "--corpus", str(corpus), "--family", "blstm",
                      "--setup", SETUP, "--n-steps", str(WINDOW.n_steps), "--span-k", str(WINDOW.span_k),
                      "--hop", str(WINDOW.hop), "--batch-size", str(BATCH), "--repeats", "1", "--epoch",
                      "--child", way])


def line_at(xs: list[float], ys: list[float], x: float) -> float:
    """The value at x of the least-squares line through the points (through the origin for a single point)."""
    if len(xs) == 1:
        return ys[0] * x / xs[0]
    slope, icept = np.polyfit(xs, ys, 1)
    return float(slope * x + icept)


def measure_scale(args, scale: int, corpus: Path, rows: list, pauses: list) -> dict:
    """Every figure of one scale."""
    profile = replace(PROFILES["paper"], name="paper" if scale == 1 else f"paper_x{scale}",
                      n_sessions=args.sessions * scale)
    row = {"scale": scale, "sessions": profile.n_sessions, "profile": profile.name}
    with paused(args.pause_paper, pauses):
        row["load_before_timing"] = os.getloadavg()[0]
        t0 = time.perf_counter()
        generate(corpus, profile, seed=args.seed)
        t1 = time.perf_counter()
        ensure_splits(corpus)  # prepares the corpus (Procrustes, outliers, normalisation) and splits it
        t2 = time.perf_counter()
        ensure_features(corpus)
        t3 = time.perf_counter()
    row.update(hours=hours(corpus), generate_s=t1 - t0, prepare_s=t2 - t1, features_s=t3 - t2)
    row["disk"] = disk_bytes(corpus)
    print(f"{scale}x: {row['sessions']} sessions, {row['hours']:.2f} h; generate {row['generate_s']:.0f} s, "
          f"prepare {row['prepare_s']:.0f} s, features {row['features_s']:.0f} s, "
          f"disk {row['disk']['total'] / GB:.2f} GB", flush=True)

    row["lazy"] = memory_child(corpus, "lazy")
    done = [(r["scale"], r["eager"]["epoch_mb"]) for r in rows if not r["eager"].get("estimated")]
    per_window = WINDOW.n_steps * (40 * 4 + WINDOW.span_k * 13)  # the stacked set's bytes (lazy_windows.py)
    guess = line_at(*zip(*done), scale) if done else 2.5 * row["lazy"]["windows"] * per_window / 2 ** 20
    row["available_gb"] = available_gb()
    row["eager_predicted_mb"] = guess
    if guess * 2 ** 20 / GB + args.memory_margin <= row["available_gb"]:
        row["eager"] = memory_child(corpus, "eager")
    else:  # the line through the measured scales (at least two of them: the first is always run or refused)
        if len(done) < 2:
            raise SystemExit(f"{scale}x: the stacked build would need about {guess * 2 ** 20 / GB:.1f} GB of the "
                             f"{row['available_gb']:.1f} GB available, and fewer than two smaller scales "
                             "were measured to estimate it from")
        row["eager"] = {"estimated": True, "epoch_mb": guess, "from_scales": [s for s, _ in done],
                        "windows": row["lazy"]["windows"]}
    for way in ("eager", "lazy"):
        r = row[way]
        print(f"   {way}: {r['windows']} windows, peak growth over an epoch {r['epoch_mb'] * 2 ** 20 / GB:.2f} GB"
              + (" (estimated)" if r.get("estimated") else f", anonymous {r['anon_mb']:.0f} MB, "
                                                          f"file-backed {r['file_mb']:.0f} MB"), flush=True)

    with paused(args.pause_paper, pauses):
        row["load_before_epochs"] = os.getloadavg()[0]
        row["epoch"] = {}
        for key, (n, threads) in RUNS.items():
            out = epoch_child(args, corpus, n, threads)
            row["epoch"][key] = {**epoch_figures(out, args), "tries": out["tries"]}
        if scale == 1:
            whole = epoch_child(args, corpus, *RUNS[WHOLE], whole=True)
            st = whole["stamps"]
            row["whole_epoch"] = {"run": WHOLE, "seconds": whole["seconds"],
                                  "train_s": st["train"][-1] - st["train"][0],
                                  "val_s": st["val"][-1] - st["val"][0], "train_batches": len(st["train"]) - 1,
                                  "train_s_per_batch": float(np.mean(np.diff(st["train"]))),
                                  "train_median_s_per_batch": float(np.median(np.diff(st["train"])))}
    for key, e in row["epoch"].items():
        print(f"   epoch on {key}: {e['train_s_per_batch'] * 1000:.0f} ms per training batch (median "
              f"{e['train_median_s_per_batch'] * 1000:.0f}, {e['timed']} timed) x {e['train_batches']} + "
              f"{e['val_s_per_batch'] * 1000:.0f} ms per validation batch x {e['val_batches']} = {e['epoch_s']:.0f} s",
              flush=True)
    if "whole_epoch" in row:
        w = row["whole_epoch"]
        print(f"   a whole epoch on {WHOLE}: {w['seconds']:.0f} s (training {w['train_s']:.0f} s, validation "
              f"{w['val_s']:.0f} s; {w['train_s_per_batch'] * 1000:.0f} ms per training batch)", flush=True)
    return row


# ---- the estimate --------------------------------------------------------------------------------------------

FIGURES = {  # name -> how to read it from a row
    "generate_s": lambda r: r["generate_s"], "prepare_s": lambda r: r["prepare_s"],
    "features_s": lambda r: r["features_s"], "disk_gb": lambda r: r["disk"]["total"] / GB,
    "eager_peak_gb": lambda r: r["eager"]["epoch_mb"] * 2 ** 20 / GB,
    "lazy_peak_gb": lambda r: r["lazy"]["epoch_mb"] * 2 ** 20 / GB,
    **{f"epoch_s {key}": (lambda r, key=key: r["epoch"][key]["epoch_s"]) for key in RUNS},
}


def estimate(rows: list, target_hours: float) -> dict:
    """Each figure at target_hours on the line through the scales (measured ones only), and a whole protocol run."""
    out = {"hours": target_hours, "figures": {}}
    for name, read in FIGURES.items():
        pts = [(r["hours"], read(r)) for r in rows if not (name == "eager_peak_gb" and r["eager"].get("estimated"))]
        out["figures"][name] = line_at([h for h, _ in pts], [v for _, v in pts], target_hours)
    paper = results.load("paper", default={}).get("models", {})
    base = rows[0]["hours"] if rows[0]["scale"] == 1 else None
    if paper and base and rows[0]["sessions"] == PROFILES["paper"].n_sessions:  # the corpus results/paper/ used
        seconds = sum(m["train_seconds"] for m in paper.values())
        out["protocol"] = {"models": len(paper), "epochs": sum(m["epochs"] for m in paper.values()),
                           "paper_train_s": seconds, "paper_hours": base,
                           "train_s": seconds * target_hours / base}
        blstm = paper.get(f"blstm/{SETUP}")
        if blstm:
            out["blstm"] = {"epochs": blstm["epochs"],
                            "train_s": {key: blstm["epochs"] * out["figures"][f"epoch_s {key}"] for key in RUNS}}
    out["gpu"] = ("not measured: no CUDA device where the study ran (torch.cuda.is_available() is "
                  f"{torch.cuda.is_available()}); bench/bench_devices.py on a GPU machine measures one")
    return out


def markdown(rec: dict) -> str:
    """The table, the seconds per batch, the whole-epoch check and the estimate."""
    s = rec["settings"]
    runs = list(RUNS)
    lines = ["# How the cost grows with the corpus (the paper profile at 1, 2 and 4 times its sessions)", "",
             f"`{rec['command']}` at commit {rec['commit']}, {rec['wall_s'] / 60:.1f} min, on {rec['cpus']} shared CPU "
             f"cores without a GPU. Seeded corpora (seed {s['seed']}) of {s['sessions']} sessions of 12 utterances "
             "times the scale; hours of conversation, two audio channels each. Generation, preparation "
             "(`ensure_prepared`, `ensure_splits`) and features (`ensure_features`) in one process; disk: the corpus "
             "with its derived caches. Peak memory: the growth of peak resident memory over building the "
             f"{s['setup']} training windows (n {s['n_steps']}, k {s['span_k']}, hop {s['hop']}) and cutting every "
             f"batch of {s['batch']} of one epoch, stacked (`WindowSet`) or lazy (`LazyWindowSet`), each in a "
             "subprocess of `bench/bench_window_memory.py --epoch`; a lazy peak counts the pages of the "
             "memory-mapped files read (page cache). Epoch: the paper-scale speaker BLSTM "
             f"({s['hidden']} units, {s['layers']} layers, batch {s['batch']}, bf16 autocast) on lazy windows, by "
             f"`protocol.train`: the mean seconds of up to {s['timed']} training batches after {s['warmup']} (on one "
             f"process, those within {s['max_timed_s']:g} s of the first) and of {s['val_timed']} validation "
             "batches after one, "
             "each times the batches of an epoch; 2 processes: `distributed.spawn`, gloo."
             + (" The timed phases (generation, preparation, features, epochs) ran with the host's `headpose paper` "
                "run paused." if s["pause_paper"] else ""), "",
             "| scale | sessions | hours | generation (s) | prepare (s) | features (s) | disk (GB) | peak eager (GB) | "
             "peak lazy (GB) | training windows | " + " | ".join(f"epoch, {k} (s)" for k in runs) + " |",
             "|---" * (10 + len(runs)) + "|"]
    for r in rec["rows"]:
        eager = f"{FIGURES['eager_peak_gb'](r):.2f}" + (" (estimated)" if r["eager"].get("estimated") else "")
        lines.append(f"| {r['scale']}x | {r['sessions']} | {r['hours']:.2f} | {r['generate_s']:.0f} | "
                     f"{r['prepare_s']:.0f} | {r['features_s']:.0f} | {FIGURES['disk_gb'](r):.2f} | {eager} | "
                     f"{FIGURES['lazy_peak_gb'](r):.2f} | {r['lazy']['windows']} | "
                     + " | ".join(f"{r['epoch'][k]['epoch_s']:.0f}" for k in runs) + " |")
    est = [r for r in rec["rows"] if r["eager"].get("estimated")]
    if est:
        lines += ["", "Estimated: " + "; ".join(
            f"at {r['scale']}x the stacked build was not run (about {r['eager_predicted_mb'] * 2 ** 20 / GB:.1f} GB "
            f"by the line through {', '.join(f'{x}x' for x in r['eager']['from_scales'])}, with "
            f"{r['available_gb']:.1f} GB available and a {s['memory_margin']:g} GB margin): the table gives "
            "that line's value" for r in est) + "."]
    lines += ["", "Seconds per training batch, mean (median, batches timed), and per validation batch, from which "
                  "the epochs are scaled:", "", "| scale | training batches | validation batches | "
              + " | ".join(runs) + " |", "|---" * (3 + len(runs)) + "|"]
    for r in rec["rows"]:
        e = r["epoch"]
        lines.append(f"| {r['scale']}x | {e[runs[0]]['train_batches']} | {e[runs[0]]['val_batches']} | " + " | ".join(
            f"{e[k]['train_s_per_batch']:.3f} ({e[k]['train_median_s_per_batch']:.3f}, {e[k]['timed']}); "
            f"{e[k]['val_s_per_batch']:.3f}" for k in runs) + " |")
    w = rec["rows"][0].get("whole_epoch")
    if w:
        lines += ["", f"A whole epoch at {rec['rows'][0]['scale']}x on {w['run']} took {w['seconds']:.0f} s "
                      f"(protocol.train's record: training {w['train_s']:.0f} s over {w['train_batches']} batches, "
                      f"{w['train_s_per_batch']:.3f} s each (median {w['train_median_s_per_batch']:.3f}); validation "
                      f"{w['val_s']:.0f} s; and the checkpoint), against "
                      f"{rec['rows'][0]['epoch'][w['run']]['epoch_s']:.0f} s scaled from the timed batches."]
    e = rec["estimate"]
    f = e["figures"]
    lines += ["", f"## A {e['hours']:g}-hour corpus, on the line through the scales", "",
              "| generation (s) | prepare (s) | features (s) | disk (GB) | peak eager (GB) | peak lazy (GB) | "
              + " | ".join(f"epoch, {k} (s)" for k in runs) + " |", "|---" * (6 + len(runs)) + "|",
              f"| {f['generate_s']:.0f} | {f['prepare_s']:.0f} | {f['features_s']:.0f} | {f['disk_gb']:.1f} | "
              f"{f['eager_peak_gb']:.1f} | {f['lazy_peak_gb']:.2f} | "
              + " | ".join(f"{f[f'epoch_s {k}']:.0f}" for k in runs) + " |"]
    if "blstm" in e:
        b = e["blstm"]
        lines += ["", f"The {SETUP} BLSTM's {b['epochs']} epochs (as results/paper/ trained it): "
                  + ", ".join(f"{b['train_s'][k] / 3600:.1f} h on {k}" for k in runs) + "."]
    if "protocol" in e:
        p = e["protocol"]
        lines += ["", f"A whole paper protocol run: results/paper/'s {p['models']} models trained {p['epochs']} epochs "
                      f"in {p['paper_train_s'] / 3600:.1f} h (their recorded training seconds) on the "
                      f"{p['paper_hours']:.2f}-hour corpus; at {e['hours']:g} hours, with the same epochs and each "
                      f"epoch's cost in proportion to the hours, {p['train_s'] / 3600:.0f} h of training."]
    loads = "; ".join(f"{r['scale']}x {r['load_before_timing']:.1f} and {r['load_before_epochs']:.1f}"
                      for r in rec["rows"])
    lines += ["", f"Load average (1 min) as the timed phases began (generation; epochs): {loads}."]
    if rec["pauses"]:
        states = sorted({st for q in rec["pauses"] for st in q["state_after"].values()})
        minutes = sum(q["seconds"] for q in rec["pauses"]) / 60
        lines += [f"The paper run was paused {len(rec['pauses'])} times, {minutes:.1f} min in all, and was in state "
                  f"{', '.join(states)} after each resume "
                  f"({', '.join(rec['paused_states_at_end'].values())} at the end)."]
    retried = [f"{r['scale']}x {k}" for r in rec["rows"] for k, e in r["epoch"].items() if e["tries"] > 1]
    if retried:
        lines += [f"Run again after a failed first try: {', '.join(retried)}."]
    lines += ["", f"GPU: {e['gpu']}.", ""]
    return "\n".join(lines)


def main(argv=None) -> None:
    """Measure every scale, estimate the target, write the record."""
    args = parse_args(argv)
    if args.child_epoch:
        print(json.dumps(child_epoch(args)))
        return
    if args.report_only:
        rec = json.loads((Path(args.out) / "results.json").read_text())
        write(args.out, rec, markdown(rec))
        return
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _exit_on)
    t_start = time.perf_counter()
    scratch = Path(args.scratch).resolve()
    if scratch.exists():
        raise SystemExit(f"{scratch} exists: give --scratch a folder that does not (it is deleted at the end)")
    rows, pauses = [], []
    try:
        scratch.mkdir(parents=True)
        for scale in sorted(args.scales):
            corpus = scratch / f"x{scale}"
            rows.append(measure_scale(args, scale, corpus, rows, pauses))
            shutil.rmtree(corpus)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    still = {str(p): state(p) for p in sorted({p for q in pauses for p in q["pids"]})}
    if still:
        print(f"paused {len(pauses)} times; the paused processes' states now: {still}")
    settings = {"scales": sorted(args.scales), "sessions": args.sessions, "seed": args.seed, "setup": SETUP,
                "n_steps": WINDOW.n_steps, "span_k": WINDOW.span_k, "hop": WINDOW.hop, "hidden": HIDDEN,
                "layers": LAYERS, "batch": BATCH, "val_batch": VAL_BATCH, "autocast": "bf16", "warmup": args.warmup,
                "timed": args.timed, "val_timed": args.val_timed, "max_timed_s": args.max_timed_s,
                "memory_margin": args.memory_margin, "runs": RUNS,
                "pause_paper": args.pause_paper, "torch": torch.__version__}
    rec = {**provenance("cost_growth", t_start, scratch, [shlex.quote(a) for a in sys.argv[1:]]),
           "cpus": os.cpu_count(), "settings": settings, "rows": rows, "estimate": estimate(rows, args.target_hours),
           "pauses": pauses, "paused_states_at_end": still}  # corpus: the scratch folder, deleted at the end
    print(markdown(rec))
    write(args.out, rec, markdown(rec))


if __name__ == "__main__":
    main()
