"""The video: audio and motion in sync to within one frame, checked on the decoded MP4 with a click track."""

import numpy as np
import pytest

from headpose_lib.core.conventions import FPS, SAMPLE_RATE, n_samples_for_frames
from headpose_lib.core.errors import HeadposeError
from headpose_lib.evaluation import animation
from headpose_lib.evaluation.scene import Partner

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
SIZE = (160, 120)  # small, so a 60 s render stays quick


def click_track(n_frames: int, steps: list[int], delay_s: float = 0.0):
    """A head that turns 30 degrees at each step frame, and speech that is silent but for a click at each."""
    track = np.zeros((n_frames, 3))
    audio = np.zeros(n_samples_for_frames(n_frames), np.float32)
    for i, k in enumerate(steps):
        track[k:, 1] = 30.0 * ((i + 1) % 2)  # yaw 30, 0, 30, ... from each step on
        s = n_samples_for_frames(k) + int(round(delay_s * SAMPLE_RATE))
        audio[s:s + 80] = 0.8 * np.sin(2 * np.pi * 1000 * np.arange(80) / SAMPLE_RATE)  # a 5 ms click
    return track, audio


def measured_offsets(path, n_steps: int) -> np.ndarray:
    """Audio click time minus video step time (s) of each step, from the decoded MP4."""
    info = animation.probe(path)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]).astype(np.float32)
    change = np.abs(np.diff(frames, axis=0)).mean(axis=(1, 2, 3))  # (n - 1,) change into frame j + 1
    video = info["frame_times"][1 + np.flatnonzero(change > 0.5 * change.max())]
    a = np.abs(info["audio"])
    loud = np.flatnonzero(a > 0.2)
    onsets = loud[np.insert(np.diff(loud) > animation.AUDIO_RATE * 0.1, 0, True)] / animation.AUDIO_RATE
    assert len(video) == len(onsets) == n_steps, (video, onsets)
    return onsets - video


def test_audio_and_motion_agree_within_a_frame_at_the_end_of_60_s(tmp_path):
    n = int(round(60.0 * FPS))
    steps = [int(FPS), n // 2, n - int(0.5 * FPS)]  # 1 s, 30 s and 59.5 s
    track, audio = click_track(n, steps)
    out = animation.render([Partner(track, "click head", "A")], audio, tmp_path / "sync.mp4", fps=59.94,
                           size=SIZE, strip=False, progress=False)
    info = animation.probe(out)
    assert abs(info["frame_times"][-1] - (n - 1) / FPS) < 1e-3  # 59.94 fps exactly, not 60
    offsets = measured_offsets(out, len(steps))
    print("audio minus video (ms):", np.round(1000 * offsets, 1))
    assert np.all(np.abs(offsets) < 1.0 / FPS), offsets


def test_the_check_sees_audio_two_frames_late(tmp_path):
    n = int(round(5.0 * FPS))
    track, audio = click_track(n, [int(2 * FPS)], delay_s=2.0 / FPS)
    out = animation.render([Partner(track, "click head")], audio, tmp_path / "late.mp4", fps=59.94, size=SIZE,
                           strip=False, progress=False)
    (offset,) = measured_offsets(out, 1)
    assert abs(offset - 2.0 / FPS) < 0.5 / FPS


def test_render_writes_a_whole_mp4_or_nothing(tmp_path):
    track = np.zeros((30, 3))
    out = animation.render([Partner(track, "a", "A", True), Partner(track + 5, "b", "B")], None,
                           tmp_path / "two.mp4", fps=29.97, size=SIZE, progress=False)
    assert out.read_bytes()[4:8] == b"ftyp" and [p.name for p in tmp_path.iterdir()] == ["two.mp4"]
    info = animation.probe(out)
    assert len(info["frame_times"]) == 15 and len(info["audio"]) > 0  # 30 frames at 59.94 fps = 15 at 29.97
    with pytest.raises(HeadposeError, match="NaN"):
        animation.render([Partner(np.full((30, 3), np.nan), "bad")], None, tmp_path / "bad.mp4", progress=False)
    with pytest.raises(HeadposeError, match="mp4"):
        animation.render([Partner(track, "a")], None, tmp_path / "bad.avi", progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["two.mp4"]
