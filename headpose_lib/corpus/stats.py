"""Motion statistics (paper section 3.2): per-utterance statistics of rotation and its deltas, and Table 1.

Delta 1 is the frame-to-frame difference x[t] - x[t-1]; delta 2 is the difference of delta 1. Both are
per frame at 59.94 fps, in the units of the track (normalised units in the paper's tables).

How we read "the median of the absolute minima and maxima": for every utterance of a group (say, speaker A)
take the minimum and the maximum of delta d on axis a; pool the absolute values of all these minima and
maxima (two numbers per utterance) and take their median. One number per group, delta and axis.

A group without tracks (the roles of an untracked partner) has NaN cells, which the text tables print as "-".
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np

from headpose_lib.core.conventions import AXES
from headpose_lib.core.errors import HeadposeError

KINDS = ("rotation", "delta1", "delta2")
STATS = ("std", "max", "min", "mean")
GROUPS = ("speaker_A", "speaker_B", "listener_A", "listener_B")
# "a little smoother than our recorded motion" (section 7), yet moving: the band a prediction / recorded ratio
# of delta statistics must lie in; a still prediction gives 0 and a copy of the recording 1, both outside
SMOOTHER = (0.2, 1.0)


def delta(x: np.ndarray, order: int) -> np.ndarray:
    """Delta `order` along time: x[t] - x[t-1] applied `order` times, shape (T - order, ...)."""
    return np.diff(x, n=order, axis=0) if order else x


def utterance_stats(track: np.ndarray) -> np.ndarray:
    """Statistics of one track (T, 3): array (kind, stat, axis) = (3, 4, 3) over rotation, delta 1, delta 2."""
    out = np.empty((len(KINDS), len(STATS), 3))
    for k in range(len(KINDS)):
        d = delta(track, k)  # (T - k, 3)
        out[k] = [np.nanstd(d, 0), np.nanmax(d, 0), np.nanmin(d, 0), np.nanmean(d, 0)]
    return out


def stats_table(tracks: Iterable[np.ndarray]) -> np.ndarray:
    """Statistics of many tracks stacked: (n_tracks, kind, stat, axis); (0, 3, 4, 3) for no tracks."""
    per = [utterance_stats(t) for t in tracks]
    return np.stack(per) if per else np.empty((0, len(KINDS), len(STATS), 3))


def median_abs_extrema(per_utt: np.ndarray, kind: int) -> np.ndarray:
    """Median over the pooled |min| and |max| per utterance of `kind`; per_utt is (n, kind, stat, axis)."""
    ext = np.abs(np.concatenate([per_utt[:, kind, STATS.index("max")], per_utt[:, kind, STATS.index("min")]]))
    return np.nanmedian(ext, axis=0)  # (3,)


def table1(groups: Mapping[str, Sequence[np.ndarray]]) -> dict:
    """Table 1 in the layout of tables.json: {group: {"delta1": [x, y, z], "delta2": [x, y, z]}}; NaN without data."""
    return table_from_stats({name: stats_table(tracks) for name, tracks in groups.items()})


def table_from_stats(per_group: Mapping[str, np.ndarray]) -> dict:
    """Table 1 from each group's per-utterance statistics (n, kind, stat, axis), as `stats_table` gives them."""
    out = {}
    for name, per in per_group.items():
        if not len(per):
            out[name] = {"delta1": [float("nan")] * 3, "delta2": [float("nan")] * 3}
            continue
        out[name] = {"delta1": median_abs_extrema(per, 1).round(6).tolist(),
                     "delta2": median_abs_extrema(per, 2).round(6).tolist()}
    return out


def as_array(table: Mapping[str, Mapping[str, Sequence[float]]]) -> np.ndarray:
    """A table dict as an array (group, delta, axis) = (4, 2, 3) in GROUPS order."""
    return np.array([[table[g]["delta1"], table[g]["delta2"]] for g in GROUPS], dtype=float)


def ratio_table(ours: Mapping, reference: Mapping) -> np.ndarray:
    """Cell-wise ratio ours / reference, shape (4, 2, 3)."""
    return as_array(ours) / as_array(reference)


def has_data(table: Mapping) -> list[str]:
    """The groups of a table whose cells are numbers (not NaN for lack of tracks), in GROUPS order."""
    return [g for g in GROUPS if g in table and np.isfinite(np.array([table[g]["delta1"], table[g]["delta2"]], float)).all()]


def format_side_by_side(ours: Mapping, reference: Mapping, title: str = "", label: str = "ref") -> str:
    """A text table of ours, the reference (its column named `label`) and their ratio per cell ("-" without data)."""
    # label says what the reference is: "paper" for the paper's tables, "test" for the recorded test
    # utterances' Table 1, "corpus" for the whole corpus's
    if not isinstance(label, str) or not label or len(label.split()) != 1:
        raise HeadposeError(None, f"label must be one word naming the reference column, got {label!r}")
    a, b = as_array(ours), as_array(reference)
    w = max(5, len(label))  # the reference column's width
    cell = 5 + 1 + w + 1 + 5  # ours, the reference and the ratio under each axis
    lines = [title] if title else []
    lines.append(f"{'group':<11} {'delta':<6} " + "  ".join(f"{ax:>{cell}}" for ax in AXES))
    lines.append(f"{'':<11} {'':<6} " + "  ".join(f"{'ours':>5} {label:>{w}} {'ratio':>5}" for _ in AXES))
    for gi, g in enumerate(GROUPS):
        for di, d in enumerate(("delta1", "delta2")):
            cells = "  ".join(" ".join(f"{v:{f}}" if np.isfinite(v) else f"{'-':>{f.split('.')[0]}}" for v, f in
                                       ((a[gi, di, k], "5.3f"), (b[gi, di, k], f"{w}.3f"), (a[gi, di, k] / b[gi, di, k], "5.2f")))
                              for k in range(3))
            lines.append(f"{g:<11} {d:<6} {cells}")
    return "\n".join(lines)
