"""Progress bars that behave in terminals, notebooks and headless CI logs."""

from __future__ import annotations

import os
import sys
from typing import Iterable, TypeVar

from tqdm import tqdm as _tqdm

T = TypeVar("T")


def progress(iterable: Iterable[T] | None = None, *, desc: str = "", total: int | None = None,
             disable: bool | None = None, unit: str = "it") -> _tqdm:
    """A plain tqdm bar on stderr; quiet when HEADPOSE_PROGRESS=0, sparse when stderr is not a terminal."""
    if disable is None:
        disable = os.environ.get("HEADPOSE_PROGRESS", "1") == "0"
    interactive = sys.stderr.isatty()
    return _tqdm(iterable, desc=desc, total=total, disable=disable, unit=unit, file=sys.stderr,
                 mininterval=0.1 if interactive else 5.0, dynamic_ncols=interactive, leave=interactive or None)
