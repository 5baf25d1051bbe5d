"""Reading audio (formats, rates, channels, bad files) and the deterministic PCM16 WAV writer."""

from __future__ import annotations

import hashlib
import wave

import numpy as np
import pytest
import soundfile as sf

from headpose_lib.core.errors import HeadposeError
from headpose_lib.corpus.audio import load_audio, to_pcm16, write_wav
from headpose_lib.features import filterbank as F

SR = 16000


def _tone(seconds: float = 0.5, sr: int = SR, hz: float = 440.0, amp: float = 0.5) -> np.ndarray:
    """A sine tone as float32, (n,)."""
    t = np.arange(int(seconds * sr)) / sr
    return (amp * np.sin(2 * np.pi * hz * t)).astype(np.float32)


def _one_line_naming(err: pytest.ExceptionInfo, path) -> str:
    """The error's message, checked to be one line that names the file."""
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    return msg


@pytest.mark.parametrize("fmt,subtype,tol", [("WAV", "PCM_16", 1 / 32768), ("WAV", "PCM_24", 1e-6),
                                             ("WAV", "PCM_32", 1e-7), ("WAV", "FLOAT", 0), ("WAV", "DOUBLE", 0),
                                             ("FLAC", "PCM_16", 1 / 32768), ("FLAC", "PCM_24", 1e-6)])
def test_reads_integer_and_float_wav_and_flac(tmp_path, fmt, subtype, tol):
    x = _tone()
    path = tmp_path / f"a.{fmt.lower()}"
    sf.write(path, x, SR, format=fmt, subtype=subtype)
    y = load_audio(path)
    assert y.dtype == np.float32 and y.shape == x.shape
    assert np.abs(y - x).max() <= tol


def test_int32_full_scale_reads_as_one(tmp_path):
    pcm = np.array([0, 2**31 - 1, -(2**31), 2**30] * 200, dtype=np.int32)
    sf.write(tmp_path / "i32.wav", pcm, SR, subtype="PCM_32")
    y = load_audio(tmp_path / "i32.wav")
    np.testing.assert_allclose(y[:4], [0.0, 1.0, -1.0, 0.5], atol=1e-7)


def test_stereo_mixes_to_mean_or_picks_a_channel(tmp_path):
    left, right = _tone(hz=440), _tone(hz=1000, amp=0.25)
    sf.write(tmp_path / "st.wav", np.stack([left, right], 1), SR, subtype="FLOAT")
    np.testing.assert_allclose(load_audio(tmp_path / "st.wav"), (left + right) / 2, atol=1e-7)
    np.testing.assert_array_equal(load_audio(tmp_path / "st.wav", channel=0), left)
    np.testing.assert_array_equal(load_audio(tmp_path / "st.wav", channel=1), right)
    for bad in (2, -1, True, "left"):
        with pytest.raises(HeadposeError, match="channel") as e:
            load_audio(tmp_path / "st.wav", channel=bad)
        _one_line_naming(e, tmp_path / "st.wav")


@pytest.mark.parametrize("sr", [44100, 48000, 8000])
def test_other_rates_are_resampled_to_16k(tmp_path, sr):
    sf.write(tmp_path / "r.wav", _tone(1.0, sr, hz=700), sr, subtype="FLOAT")
    y = load_audio(tmp_path / "r.wav")
    assert len(y) == SR  # exactly 1 s at 16 kHz
    inner = slice(200, -200)  # the polyphase filter's start-up at either end
    assert np.abs(y - _tone(1.0, SR, hz=700))[inner].max() < 2e-3
    edges = F._mel_to_hz(np.linspace(0, F._hz_to_mel(SR / 2), F.N_BANDS + 2))  # (42,) band edges in Hz
    bands = edges[2:] < 0.45 * min(sr, SR)  # 8 kHz audio has nothing above 4 kHz, the 16 kHz tone's leakage has
    f, ref = F.log_filterbank(y), F.log_filterbank(_tone(1.0, SR, hz=700))  # (59, 40)
    np.testing.assert_allclose(f[2:-2, bands], ref[2:-2, bands], atol=1e-2)


def test_silence_is_the_log_floor_not_an_error(tmp_path):
    write_wav(tmp_path / "quiet.wav", np.zeros(SR, np.float32))
    f = F.log_filterbank(load_audio(tmp_path / "quiet.wav"))
    assert f.shape == (59, 40) and (f == np.float32(np.log(F.LOG_FLOOR))).all()


def test_bad_files_are_one_line_errors_naming_the_file(tmp_path):
    (tmp_path / "garbage.wav").write_bytes(b"RIFF\x00\x00not really a wave file at all" * 10)
    (tmp_path / "folder.wav").mkdir()
    sf.write(tmp_path / "empty.wav", np.zeros(0, np.float32), SR, subtype="PCM_16")
    nan = _tone()
    nan[1234] = np.nan
    sf.write(tmp_path / "nan.wav", nan, SR, subtype="FLOAT")
    inf = _tone()
    inf[5] = -np.inf
    sf.write(tmp_path / "inf.wav", np.stack([_tone(), inf], 1), SR, subtype="FLOAT")  # bad in channel 1 only
    sf.write(tmp_path / "short.wav", _tone(0.03), SR, subtype="PCM_16")  # 480 samples < 534
    sf.write(tmp_path / "short48k.wav", _tone(0.03, 48000), 48000, subtype="PCM_16")  # 480 after resampling
    cases = {"missing.wav": "does not exist", "folder.wav": "not a file", "garbage.wav": "cannot read audio",
             "empty.wav": "no samples", "nan.wav": "NaN or inf .*sample 1234", "inf.wav": "NaN or inf .*sample 5",
             "short.wav": "shorter than one analysis window", "short48k.wav": "480 samples at 16000 Hz"}
    for name, words in cases.items():
        with pytest.raises(HeadposeError, match=words) as e:
            load_audio(tmp_path / name)
        _one_line_naming(e, tmp_path / name)


def test_shortest_readable_audio_is_one_window(tmp_path):
    sf.write(tmp_path / "w.wav", _tone(1.0)[:F.WIN_LENGTH], SR, subtype="PCM_16")
    assert F.log_filterbank(load_audio(tmp_path / "w.wav")).shape == (2, 40)  # frames at 0 and 1/59.94 s


def test_write_wav_is_deterministic_pcm16_and_round_trips(tmp_path):
    x = _tone(0.25)
    a, b = write_wav(tmp_path / "a.wav", x), write_wav(tmp_path / "b.wav", x.astype(np.float64))
    assert a.read_bytes() == b.read_bytes() and len(a.read_bytes()) == 44 + 2 * len(x)
    with wave.open(str(a)) as w:
        assert (w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()) == (1, 2, SR, len(x))
    assert hashlib.sha256(a.read_bytes()).hexdigest() == hashlib.sha256(
        write_wav(tmp_path / "a.wav", x).read_bytes()).hexdigest()  # overwriting gives the same file
    assert np.abs(load_audio(a) - x).max() <= 0.5 / 32768  # quantisation only
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.wav", "b.wav"]  # no temporary files left


def test_write_wav_clips_passes_int16_and_keeps_rate(tmp_path):
    assert to_pcm16(np.array([1.0, -1.0, 2.0, -3.0, 0.5])).tolist() == [32767, -32768, 32767, -32768, 16384]
    pcm = (np.arange(2000) - 1000).astype(np.int16)
    write_wav(tmp_path / "i.wav", pcm, 22050)
    data, sr = sf.read(tmp_path / "i.wav", dtype="int16")
    assert sr == 22050 and np.array_equal(data, pcm)


def test_write_wav_refuses_bad_samples(tmp_path):
    cases = [(np.array([0.0, np.nan]), SR, "NaN"), (np.zeros((10, 2)), SR, "shape"),
             (np.zeros(10, np.int32), SR, "dtype"), (np.zeros(10), 0, "sample rate"), (np.zeros(10), 1.5, "rate")]
    for samples, sr, words in cases:
        with pytest.raises(HeadposeError, match=words) as e:
            write_wav(tmp_path / "x.wav", samples, sr)
        _one_line_naming(e, tmp_path / "x.wav")
    with pytest.raises(HeadposeError, match="does not exist"):
        write_wav(tmp_path / "no" / "x.wav", np.zeros(10))
    assert not (tmp_path / "x.wav").exists()
