"""The `headpose` command: generate and prepare corpora (more subcommands join as the project grows)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .errors import HeadposeError


def _generate(args) -> None:
    """headpose corpus generate"""
    from .generator import PROFILES, generate
    if args.profile not in PROFILES:
        raise HeadposeError(None, f"unknown profile {args.profile!r}: choose from {sorted(PROFILES)}")
    t0 = time.perf_counter()
    out = generate(args.out, args.profile, args.seed, overwrite=args.overwrite)
    print(f"wrote the {args.profile} corpus (seed {args.seed}) to {out} in {time.perf_counter() - t0:.1f} s")


def _prepare(args) -> None:
    """headpose corpus prepare"""
    from .prepare import prepare
    t0 = time.perf_counter()
    p = prepare(args.dir, z_threshold=args.z_threshold, force=args.force)
    n_out = sum(r["kept"] == "0" for r in p.table)
    print(f"prepared {len(p.table)} utterances ({n_out} removed as failed reconstructions) into {p.root} "
          f"in {time.perf_counter() - t0:.1f} s")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser for all subcommands."""
    ap = argparse.ArgumentParser(prog="headpose", description="Predicting head pose in dyadic conversation.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    sub = ap.add_subparsers(dest="command", required=True)
    corpus = sub.add_parser("corpus", help="make, prepare and check corpora").add_subparsers(dest="action", required=True)
    g = corpus.add_parser("generate", help="generate the synthetic two-actor dyadic corpus")
    g.add_argument("--profile", default="quick", help="quick (CI size, about 30 minutes of speech) or paper (3600 utterances)")
    g.add_argument("--seed", type=int, default=0, help="every random choice flows from this seed")
    g.add_argument("--out", type=Path, required=True, help="corpus folder to write")
    g.add_argument("--overwrite", action="store_true", help="replace a corpus already in --out")
    g.set_defaults(func=_generate)
    p = corpus.add_parser("prepare", help="recover rigid rotation, remove failed reconstructions, normalise")
    p.add_argument("dir", type=Path, help="corpus folder")
    p.add_argument("--z-threshold", type=float, default=15.0, help="robust z-score above which a track is an outlier")
    p.add_argument("--force", action="store_true", help="prepare again even if derived/prepared is current")
    p.set_defaults(func=_prepare)
    from .corpus_check import add_check_parser
    from .importers import add_import_parser
    add_import_parser(corpus)
    add_check_parser(corpus)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point: run a subcommand; bad input gives a one-line message and exit status 2."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except HeadposeError as exc:
        if args.debug:
            raise
        print(f"headpose: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("headpose: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
