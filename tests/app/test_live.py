"""`headpose live` and LiveHead: the stream equals the causal model run offline, and bad streams fail in one line."""

import io
import sys

import numpy as np
import pytest
import soundfile as sf
import torch

from headpose_lib.app import live
from headpose_lib.app.cli import main
from headpose_lib.app.predict import check_causal, speech_features
from headpose_lib.corpus.audio import load_audio
from headpose_lib.models import blstm, causal
from headpose_lib.training.cache import load_model
from headpose_lib.training.checkpoint import save_checkpoint

NORMS = {"feature_norm": {"mean": [-8.0] * 40, "std": [3.0] * 40},
         "motion_norm": {"mean_deg": [1.0, -2.0, 0.5], "std_deg": [4.0, 6.0, 2.0]}}


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    """Causal listener checkpoints with look-ahead 0 and 6, and a BLSTM one."""
    d = tmp_path_factory.mktemp("live")
    torch.manual_seed(0)
    out = {}
    for L in (0, 6):
        model = causal.CausalLSTM(causal.CausalConfig(n_hidden=8, lookahead=L))
        save_checkpoint(d / f"causal{L}.pt", model, model.model_config(),
                        extra={"role": "listener", "window": {"n_steps": 32, "span_k": 1, "hop": 8}, **NORMS})
        out[L] = d / f"causal{L}.pt"
    b = blstm.BLSTM(blstm.BLSTMConfig(n_hidden=4, n_layers=1, span_k=3))
    save_checkpoint(d / "blstm.pt", b, b.model_config(),
                    extra={"role": "listener", "window": {"n_steps": 32, "span_k": 3, "hop": 8}, **NORMS})
    out["blstm"] = d / "blstm.pt"
    return out


@pytest.fixture(scope="module")
def speech(tmp_path_factory):
    """2 s of a syllable-rate modulated tone at 16 kHz."""
    t = np.arange(32000) / 16000
    x = 0.3 * np.sin(2 * np.pi * 180 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 4 * t))
    path = tmp_path_factory.mktemp("speech") / "speech.wav"
    sf.write(path, x, 16000, subtype="PCM_16")
    return path


def streamed(ckpt_path, samples, sizes):
    model, ckpt = load_model(ckpt_path)
    head, out, i, j = live.LiveHead(model, ckpt), [], 0, 0
    while i < len(samples):
        out.append(head.push(samples[i:i + sizes[j % len(sizes)]]))
        i, j = i + sizes[j % len(sizes)], j + 1
    out.append(head.finish())
    return np.concatenate(out)


@pytest.mark.parametrize("L", [0, 6])
@pytest.mark.parametrize("sizes", [[160], [800], [37, 1000, 3], [32000]])
def test_the_stream_equals_the_causal_model_offline(ckpts, speech, L, sizes):
    model, ckpt = load_model(ckpts[L])
    offline = causal.predict_utterance(model, speech_features(speech, ckpt["extra"]["feature_norm"]))  # (T, 3)
    offline = offline * np.float32([4.0, 6.0, 2.0]) + np.float32([1.0, -2.0, 0.5])  # degrees
    got = streamed(ckpts[L], load_audio(speech), sizes)
    assert got.shape == offline.shape and np.abs(got - offline).max() < 1e-5


def test_a_frame_leaves_with_the_chunk_that_completes_its_look_ahead(ckpts, speech):
    from headpose_lib.features.filterbank import HALF_WINDOW, frame_instants
    model, ckpt = load_model(ckpts[6])
    head, x = live.LiveHead(model, ckpt), load_audio(speech)
    end = frame_instants(20 + 6 + 1)[-1] + HALF_WINDOW  # feature frame 26, which determines head frame 20
    assert len(head.push(x[:end - 1])) == 20 and len(head.push(x[end - 1:end])) == 1


def test_bidirectional_other_role_and_other_lookahead_are_refused(ckpts):
    from headpose_lib.core.errors import HeadposeError
    with pytest.raises(HeadposeError, match="reads the whole utterance"):
        check_causal(load_model(ckpts["blstm"])[1])
    with pytest.raises(HeadposeError, match="not the speaker's"):
        check_causal(load_model(ckpts[6])[1], "speaker")
    with pytest.raises(HeadposeError, match="looks 6 frames ahead, not 3"):
        check_causal(load_model(ckpts[6])[1], "listener", 3)


def test_cli_writes_a_csv_line_per_frame_and_reports_its_latency(ckpts, speech, capsys):
    assert main(["live", str(speech), "--model", str(ckpts[6]), "--role", "listener", "--fast"]) == 0
    out, err = capsys.readouterr()
    lines = out.strip().splitlines()
    model, ckpt = load_model(ckpts[6])
    want = causal.predict_utterance(model, speech_features(speech, ckpt["extra"]["feature_norm"]))
    assert lines[0] == "time,x,y,z" and len(lines) == 1 + len(want)
    t, x, y, z = map(float, lines[61].split(","))
    assert t == pytest.approx(60 * 1001 / 60000, abs=1e-4) and x == pytest.approx(want[60, 0] * 4 + 1, abs=2e-3)
    assert "p99" in err and "look-ahead 6 frames" in err and "real time" in err


class Stdin:
    """A stand-in for sys.stdin whose .buffer yields the given bytes in small reads."""

    def __init__(self, data: bytes):
        self.buffer = io.BufferedReader(io.BytesIO(data), buffer_size=97)


def live_stdin(monkeypatch, capsys, data: bytes, *args):
    monkeypatch.setattr(sys, "stdin", Stdin(data))
    rc = main(["live", "-", "--role", "listener", *args])
    return rc, *capsys.readouterr()


def test_raw_pcm_on_stdin_gives_the_same_frames_as_the_file(ckpts, speech, monkeypatch, capsys):
    pcm = sf.read(speech, dtype="int16")[0].astype("<i2").tobytes()
    rc, out, _ = live_stdin(monkeypatch, capsys, pcm, "--model", str(ckpts[0]))
    assert rc == 0
    assert main(["live", str(speech), "--model", str(ckpts[0]), "--role", "listener", "--fast"]) == 0
    assert out == capsys.readouterr().out


def test_bad_streams_get_one_line_and_silence_keeps_going(ckpts, monkeypatch, capsys):
    m = ["--model", str(ckpts[0])]
    rc, out, err = live_stdin(monkeypatch, capsys, b"\x00\x01" * 20000 + b"\x07", *m)
    assert rc == 2 and "ended mid-sample: 1 stray byte" in err and len(err.strip().splitlines()) == 1
    assert len(out.splitlines()) > 1  # the frames before the break were written as they came
    rc, _, err = live_stdin(monkeypatch, capsys, b"RIFF" + bytes(4000), *m)
    assert rc == 2 and "not raw PCM" in err
    loud = np.full(4000, 1000.0, "<f4").tobytes()
    rc, _, err = live_stdin(monkeypatch, capsys, loud, *m, "--format", "f32le")
    assert rc == 2 and "far outside [-1, 1]" in err
    rc, _, err = live_stdin(monkeypatch, capsys, bytes(4000), *m, "--rate", "44100")
    assert rc == 2 and "must be 16 kHz" in err
    rc, out, err = live_stdin(monkeypatch, capsys, bytes(2 * 16000 * 60), *m)  # a minute of digital silence
    assert rc == 0 and len(out.splitlines()) == 1 + 3596 and "latency" in err
    rc, _, err = live_stdin(monkeypatch, capsys, b"", *m)
    assert rc == 2 and "shorter than one analysis window" in err


def test_predict_gives_the_causal_model_offline_and_checks_the_lookahead(ckpts, speech, tmp_path, capsys):
    import csv
    out = tmp_path / "head.csv"
    base = ["predict", str(speech), "--model", str(ckpts[6]), "--role", "listener", "--out", str(out), "--quiet"]
    assert main(base + ["--lookahead", "6"]) == 0
    rows = np.array([[float(r[a]) for a in "xyz"] for r in csv.DictReader(out.open())])
    capsys.readouterr()  # predict's own report
    assert main(["live", str(speech), "--model", str(ckpts[6]), "--role", "listener", "--fast"]) == 0
    streamed = np.array([list(map(float, line.split(",")[1:])) for line in capsys.readouterr().out.splitlines()[1:]])
    assert rows.shape == streamed.shape and np.abs(rows - streamed).max() < 2e-3  # the CSVs' rounding
    assert main(base + ["--lookahead", "3"]) == 2 and "looks 6 frames ahead, not 3" in capsys.readouterr().err
    assert main(base[:3] + [str(ckpts["blstm"])] + base[4:] + ["--lookahead", "6"]) == 2
    assert "has no look-ahead" in capsys.readouterr().err


def test_a_file_is_read_at_real_time_pace_unless_fast(ckpts, tmp_path, capsys):
    import time
    path = tmp_path / "half.wav"
    sf.write(path, 0.1 * np.sin(np.arange(8000) / 5.0), 16000, subtype="PCM_16")  # 0.5 s
    t0 = time.perf_counter()
    assert main(["live", str(path), "--model", str(ckpts[0]), "--role", "listener", "--chunk-ms", "50"]) == 0
    assert time.perf_counter() - t0 >= 0.45  # the last chunk arrives when its last sample would have been spoken
    assert "real time" not in capsys.readouterr().err  # a paced run has no speed to report
