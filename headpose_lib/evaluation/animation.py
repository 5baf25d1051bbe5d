"""A head you can watch: the 62-point face template turned by predicted angles, heads side by side.

Each head is the landmark template of `synthetic/face.py` (millimetres, X right, Y up, Z towards the camera) rotated by
R = Ry(yaw) Rx(nod) Rz(roll) of `core/rotation.py` about the head's pivot, and drawn in front view (X, Y) with
the points shaded by depth, so a nod moves the nose up and down, a shake left and right and a roll tilts the
face. A line from the nose bridge along the face direction makes the pose readable at a glance.

`animate` returns a matplotlib FuncAnimation; `to_html` embeds it as JavaScript that plays in a notebook
without a server, and `save_gif` writes it with Pillow (no ffmpeg needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from headpose_lib.core.conventions import FPS
from headpose_lib.core.rotation import euler_to_matrix
from headpose_lib.synthetic import face

NOSE_MM = 60.0  # length of the face-direction line


def head_points(angles_deg: np.ndarray, actor: str | None = None) -> np.ndarray:
    """The template's landmarks (T, 62, 3) in millimetres for rotations (T, 3) in degrees."""
    r = euler_to_matrix(np.asarray(angles_deg, np.float64))  # (T, 3, 3)
    return np.einsum("tij,nj->tni", r, face.template(actor))  # (T, 62, 3)


def face_direction(angles_deg: np.ndarray) -> np.ndarray:
    """Nose bridge and a point NOSE_MM ahead of it along the face direction, (T, 2, 3) millimetres."""
    r = euler_to_matrix(np.asarray(angles_deg, np.float64))  # (T, 3, 3)
    base = face.PIVOT_TO_NASION_MM
    tip = base + np.array([0.0, 0.0, NOSE_MM])
    return np.einsum("tij,nj->tni", r, np.stack([base, tip]))  # (T, 2, 3)


def animate(tracks: dict[str, np.ndarray], actors: dict[str, str] | None = None, fps_out: float = 15.0,
            title: str = ""):
    """Animate heads side by side, one per track (T, 3) degrees at 59.94 fps, resampled to fps_out frames."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    names = list(tracks)
    n = min(len(t) for t in tracks.values())
    frames = np.arange(0, n, FPS / fps_out).astype(int)  # source frames shown
    pts = {k: head_points(tracks[k][:n], (actors or {}).get(k)) for k in names}  # (T, 62, 3) each
    dirs = {k: face_direction(tracks[k][:n]) for k in names}
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.6), squeeze=False)
    scat, lines = [], []
    for ax, k in zip(axes[0], names):
        ax.set(xlim=(-110, 110), ylim=(-60, 180), aspect="equal", xticks=[], yticks=[], title=k)
        p = pts[k][0]
        scat.append(ax.scatter(p[:, 0], p[:, 1], c=p[:, 2], cmap="copper", s=14, vmin=-20, vmax=130))
        lines.append(ax.plot(*dirs[k][0, :, :2].T, color="tab:red", lw=2)[0])
    label = fig.suptitle(title)
    fig.tight_layout()

    def draw(i):
        f = frames[i]
        for s, ln, k in zip(scat, lines, names):
            s.set_offsets(pts[k][f, :, :2])
            s.set_array(pts[k][f, :, 2])
            ln.set_data(*dirs[k][f, :, :2].T)
        label.set_text(f"{title}  t = {f / FPS:4.1f} s")
        return [*scat, *lines, label]

    anim = FuncAnimation(fig, draw, frames=len(frames), interval=1000 / fps_out, blit=False)
    plt.close(fig)  # the animation is shown through to_html, not as a still figure
    return anim


def to_html(anim) -> str:
    """The animation as self-contained JavaScript and PNG frames, which play without a server."""
    return anim.to_jshtml(default_mode="once")


def save_gif(anim, path, fps_out: float = 15.0) -> Path:
    """Write the animation as a GIF with Pillow, atomically."""
    from matplotlib.animation import PillowWriter

    from headpose_lib.core.atomic import atomic_path
    path = Path(path)
    with atomic_path(path) as tmp:  # the temporary name ends in .gif too, which Pillow reads the format from
        anim.save(tmp, writer=PillowWriter(fps=fps_out))
    return path
