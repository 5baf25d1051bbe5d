"""Facts every stage shares: the motion's frame rate, the audio's sample rate, the actors and the rotation axes.

The corpus, the features and the models read these from here, never from the synthetic generator, so the
real-data path does not depend on the synthetic world.
"""

from __future__ import annotations

import numpy as np

FPS_NUM, FPS_DEN = 60000, 1001  # 59.94 fps, exactly (paper section 3.1)
FPS = FPS_NUM / FPS_DEN  # the motion's frame rate in frames per second
FRAME_TIME = FPS_DEN / FPS_NUM  # seconds per motion frame
SAMPLE_RATE = 16000  # audio samples per second (paper section 3.1: down sampled to 16 kHz)
ACTORS = ("A", "B")  # the two partners of every conversation
ROLES = ("speaker", "listener")
AXES = ("x", "y", "z")  # nod, yaw, roll (paper section 3.1; conventions in core/rotation.py)


def n_samples_for_frames(n_frames: int) -> int:
    """Audio samples spanning n motion frames at SAMPLE_RATE."""
    return int(round(n_frames * SAMPLE_RATE * FPS_DEN / FPS_NUM))


def round_ratio(num: np.ndarray | int, den: int) -> np.ndarray:
    """round(num / den) half up in exact integer arithmetic (num >= 0)."""
    return (2 * np.asarray(num, dtype=np.int64) + den) // (2 * den)


def n_frames_for(n_samples: int, sr: int = SAMPLE_RATE) -> int:
    """Most frames the audio lasts: the largest n with round(n * sr * 1001 / 60000) <= n_samples (data/README.md)."""
    # round(n r) <= m  <=>  n r < m + 1/2  <=>  n < (2m + 1) * 30000 / (sr * 1001)
    return max(0, ((2 * int(n_samples) + 1) * (FPS_NUM // 2) - 1) // (int(sr) * FPS_DEN))


def window_samples(sr: int = SAMPLE_RATE) -> int:
    """Length of one analysis window, 2/59.94 s, in samples at rate sr (534 at 16 kHz)."""
    return int(round_ratio(2 * sr * FPS_DEN, FPS_NUM))
