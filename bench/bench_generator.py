"""Time the corpus generator and the preparation: prints seconds per profile (median of several runs)."""

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from headpose_lib.corpus.prepare import prepare
from headpose_lib.synthetic.generator import generate


def main() -> None:
    """Generate (and prepare) a profile several times into a temporary folder and print the median times."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--profile", default="quick", help="quick or paper")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="folder for the corpus (default: a temporary one)")
    args = ap.parse_args()
    gen, prep = [], []
    for _ in range(args.repeats):
        root = Path(tempfile.mkdtemp(dir=args.out)) / "corpus"
        t0 = time.perf_counter()
        generate(root, args.profile, seed=0)
        gen.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        prepare(root)
        prep.append(time.perf_counter() - t0)
        shutil.rmtree(root.parent)
    print(f"{args.profile}: generate {statistics.median(gen):.1f} s, prepare {statistics.median(prep):.1f} s "
          f"(median of {args.repeats}; runs {[round(g, 1) for g in gen]})")


if __name__ == "__main__":
    main()
