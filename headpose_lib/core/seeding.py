"""Seeds in one place: every random choice in the project flows from these."""

from __future__ import annotations

import hashlib
import random

import numpy as np
import torch


def set_seed(seed: int) -> None:
    """Seed Python, NumPy's legacy global state and torch (CPU and CUDA)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def rng(seed: int, *keys: int | str) -> np.random.Generator:
    """An independent NumPy generator for `seed` and a path of keys (e.g. rng(7, "motion", 3))."""
    words = [seed] + [k if isinstance(k, int) else int.from_bytes(hashlib.sha256(k.encode()).digest()[:8], "little")
                      for k in keys]
    return np.random.default_rng(np.random.SeedSequence(words))
