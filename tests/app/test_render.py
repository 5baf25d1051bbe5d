"""headpose render: a corpus utterance or a speech file with motion files, to an MP4 or a still; one-line errors."""

import numpy as np
import pytest

from headpose_lib.app.cli import main
from headpose_lib.app.export import write_motion
from headpose_lib.corpus.audio import write_wav
from headpose_lib.corpus.load import load_corpus

pytest.importorskip("imageio_ffmpeg")
SMALL = ["--size", "160x120", "--quiet"]


@pytest.fixture()
def files(tmp_path):
    """A second of speech, a speaker's motion (CSV) and three listener samples (NPZ)."""
    write_wav(tmp_path / "speech.wav", (0.2 * np.sin(np.arange(16000) / 5.0)).astype(np.float32))
    t = np.arange(59)[:, None]
    write_motion(tmp_path / "speaker.csv", np.hstack([5 * np.sin(t / 9), 8 * np.cos(t / 7), 0 * t]))
    write_motion(tmp_path / "listener.npz", np.random.default_rng(0).normal(0, 3, (3, 59, 3)))
    return tmp_path


def test_render_a_speech_file_with_two_motion_files(files, capsys):
    from headpose_lib.evaluation.animation import probe
    out = files / "scene.mp4"
    argv = ["render", "--audio", str(files / "speech.wav"), "--speaker-motion", str(files / "speaker.csv"),
            "--listener-motion", str(files / "listener.npz"), "--listener-sample", "2", "--out", str(out), *SMALL]
    assert main(argv + ["--fps", "29.97"]) == 0
    assert "2 head(s)" in capsys.readouterr().out
    info = probe(out)
    assert len(info["frame_times"]) == 30 and abs(len(info["audio"]) / 48000 - 30 / (30000 / 1001)) < 0.03
    assert main(["render", "--audio", str(files / "speech.wav"), "--listener-motion", str(files / "listener.npz"),
                 "--listener-sample", "0", "--out", str(files / "one.mp4"), *SMALL]) == 0
    assert len(probe(files / "one.mp4")["frame_times"]) == 59  # 59.94 fps: every motion frame


def test_render_a_corpus_utterance_and_a_still(tiny_corpus, files, capsys):
    u = load_corpus(tiny_corpus).utterances[0]
    assert main(["render", "--utterance", u.utt_id, "--corpus", str(tiny_corpus), "--seconds", "0.5",
                 "--listener-motion", str(files / "listener.npz"), "--listener-sample", "1",
                 "--out", str(files / "utt.mp4"), *SMALL]) == 0
    assert (files / "utt.mp4").stat().st_size > 1000
    assert main(["render", "--utterance", u.utt_id, "--corpus", str(tiny_corpus), "--still", "0.5",
                 "--exaggerate", "3", "--out", str(files / "utt.png"), *SMALL]) == 0
    assert (files / "utt.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("extra, problem", [
    (["--speaker-motion", "missing.csv"], "missing.csv: file is missing"),
    (["--listener-motion", "listener.npz"], "holds 3 samples"),
    ([], "needs --speaker-motion, --listener-motion or both"),
    (["--speaker-motion", "speaker.csv", "--size", "big"], "--size must be WIDTHxHEIGHT"),
    (["--speaker-motion", "speaker.csv", "--fps", "120"], "at most 59.94"),
    (["--speaker-motion", "speaker.csv", "--start", "9"], "outside the motion"),
    (["--speaker-motion", "speaker.csv", "--still", "7"], "outside the clip"),
])
def test_bad_input_is_one_line_with_status_2(files, capsys, monkeypatch, extra, problem):
    monkeypatch.chdir(files)
    out = "x.png" if "--still" in extra else "x.mp4"
    assert main(["render", "--audio", "speech.wav", *extra, "--out", out, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("headpose: error:") and problem in err[0], err
    assert not (files / out).exists()


def test_unknown_utterance_and_wrong_ending(tiny_corpus, files, capsys):
    assert main(["render", "--utterance", "nope", "--corpus", str(tiny_corpus), "--out", str(files / "x.mp4")]) == 2
    assert "no utterance 'nope'" in capsys.readouterr().err
    assert main(["render", "--audio", str(files / "speech.wav"), "--speaker-motion", str(files / "speaker.csv"),
                 "--out", str(files / "x.avi")]) == 2
    assert "must be an .mp4" in capsys.readouterr().err
