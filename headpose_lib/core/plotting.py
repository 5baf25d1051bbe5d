"""One figure style for every notebook: consistent sizes, labelled axes with units, readable titles."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from headpose_lib.core.conventions import FPS

AXIS_NAMES = ("nod x", "yaw y", "roll z")
ROLE_COLOURS = {"speaker": "tab:blue", "listener": "tab:orange"}
ACTOR_COLOURS = {"A": "tab:red", "B": "tab:green"}
GROUP_COLOURS = {"speaker_A": "tab:red", "speaker_B": "tab:green", "listener_A": "salmon", "listener_B": "lightgreen"}  # lighter: listening


def figure(rows: int = 1, cols: int = 1, width: float = 10.0, row_height: float = 2.6, **kw):
    """A figure and axes array sized for a notebook page."""
    fig, axes = plt.subplots(rows, cols, figsize=(width, row_height * rows), squeeze=False, **kw)
    fig.set_layout_engine("constrained")
    return fig, axes


def frame_times(n_frames: int, start_frame: int = 0) -> np.ndarray:
    """Times in seconds of motion frames."""
    return (start_frame + np.arange(n_frames)) / FPS


def plot_angles(axes, track: np.ndarray, t: np.ndarray | None = None, unit: str = "degrees", **kw) -> None:
    """Draw the three rotation angles of a track (T, 3) on three axes, one per angle."""
    t = frame_times(len(track)) if t is None else t
    for k, ax in enumerate(np.ravel(axes)[:3]):
        ax.plot(t, track[:, k], **kw)
        ax.set_ylabel(f"{AXIS_NAMES[k]}\n({unit})")
    np.ravel(axes)[min(2, len(np.ravel(axes)) - 1)].set_xlabel("time (s)")
