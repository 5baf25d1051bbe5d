"""Log filterbank features: librosa agreement, exact frame timing over 10 minutes, resampling, normalisation."""

from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest
import scipy.signal

from headpose_lib.core.conventions import n_frames_for
from headpose_lib.core.errors import HeadposeError
from headpose_lib.features import filterbank as F

SR = 16000
LIBROSA_TOL = 1e-4  # max abs difference in the log domain
# librosa puts a 534 window at offset 245 of its 1024 frame: after PAD leading zeros, librosa's frame starting
# at sample s_k windows exactly our frame k, x[s_k - 267:s_k + 267]
PAD = F.HALF_WINDOW + (F.N_FFT - F.WIN_LENGTH) // 2


def _signal(seconds: float, seed: int = 0) -> np.ndarray:
    """Speech-like test audio: bursts of decaying noise, two tones and a digitally silent second, (n,)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * SR)) / SR  # (n,)
    x = 0.3 * rng.standard_normal(len(t)) * np.exp(-4 * (t % 0.7)) + 0.2 * np.sin(2 * np.pi * 220 * t)
    x += 0.05 * np.sin(2 * np.pi * 3100 * t)
    x[(t > 1.0) & (t < 2.0)] = 0.0  # silence: the log floor in every band
    return x.astype(np.float32)  # (n,)


def _librosa_log_mel(y: np.ndarray, hop: int) -> np.ndarray:
    """librosa's log mel spectrogram with our settings on y (float64), frames at multiples of hop, (n, 40)."""
    librosa = pytest.importorskip("librosa")
    window = scipy.signal.get_window("hamming", F.WIN_LENGTH, fftbins=False)  # symmetric, (534,)
    s = librosa.feature.melspectrogram(y=y, sr=SR, n_fft=F.N_FFT, hop_length=hop, win_length=F.WIN_LENGTH,
                                       window=window, center=False, power=2.0, n_mels=F.N_BANDS, htk=True,
                                       norm=None, fmin=0.0, fmax=SR / 2)  # (40, n)
    return np.log(np.maximum(s.T, F.LOG_FLOOR))  # (n, 40)


def test_mel_filterbank_is_librosas():
    librosa = pytest.importorskip("librosa")
    ref = librosa.filters.mel(sr=SR, n_fft=F.N_FFT, n_mels=F.N_BANDS, fmin=0.0, fmax=SR / 2, htk=True, norm=None)
    np.testing.assert_allclose(F.mel_filterbank(), ref, rtol=0, atol=1e-6)


def test_agrees_with_librosa_at_exact_frame_positions():
    x = _signal(4.0)  # (64000,)
    ours = F.log_filterbank(x)  # (n_frames, 40)
    padded = np.concatenate([np.zeros(PAD), x.astype(np.float64), np.zeros(F.N_FFT)])  # (n + 1269,)
    # each frame's own 1024-sample excerpt, laid end to end, so librosa's hop of 1024 frames exactly them
    excerpts = np.concatenate([padded[s:s + F.N_FFT] for s in F.frame_instants(len(ours))])
    ref = _librosa_log_mel(excerpts, hop=F.N_FFT)  # (n_frames, 40)
    assert ref.shape == ours.shape == (n_frames_for(len(x)), 40)
    assert np.abs(ours - ref).max() < LIBROSA_TOL
    assert (ours[80:110] == np.float32(np.log(F.LOG_FLOOR))).all()  # inside the silent second


def test_agrees_with_librosa_on_its_own_hop_every_15th_frame():
    x = _signal(3.0, seed=1)
    ours = F.log_filterbank(x)  # (n_frames, 40)
    # 15 frames are exactly 4004 samples, so frames 0, 15, 30, ... lie on an integer hop librosa can take
    ref = _librosa_log_mel(np.concatenate([np.zeros(PAD), x.astype(np.float64), np.zeros(F.N_FFT)]), hop=4004)
    n = min(len(ref), len(ours[::15]))
    assert n >= 10 and np.abs(ours[::15][:n] - ref[:n]).max() < LIBROSA_TOL


def test_frame_instants_are_exact_at_any_length():
    k = np.array([0, 1, 2, 14, 15, 16, 3596, 35964, 215784, 9_999_999])
    exact = [round(Fraction(int(i) * SR * 1001, 60000)) for i in k]
    assert F.frame_instants(10_000_000)[k].tolist() == exact
    hops = np.diff(F.frame_instants(100_000))
    assert set(hops.tolist()) == {266, 267} and F.frame_instants(16)[15] == 4004
    assert F.frame_starts(3).tolist() == [-267, 0, 267] and F.WIN_LENGTH == round(2 * SR * 1001 / 60000)


def test_n_frames_for_matches_the_corpus_rule():
    for n_samples in [534, 535, 4004, 4005, 9_600_000, 57_600_000, 12345, 22050]:
        for sr in (SR, 44100, 48000):
            n = n_frames_for(n_samples, sr)
            # data/README.md: audio lasts n frames when n_samples >= round(n * sr * 1001 / 60000)
            assert round(Fraction(n * sr * 1001, 60000)) <= n_samples < round(Fraction((n + 1) * sr * 1001, 60000))


def test_ten_minute_click_train_lands_on_its_exact_frame():
    n_frames = int(600 * 60000 / 1001)  # 10 minutes: 35964 frames
    instants = F.frame_instants(n_frames)  # (n_frames,)
    clicks = np.arange(500, n_frames - 5, 1001)  # 36 click frames, the last at 9 min 45 s
    x = np.zeros(instants[-1] + F.HALF_WINDOW, np.float32)  # (9_600_000,) silence
    x[instants[clicks]] = 0.5  # one-sample clicks at the exact instants of motion frames `clicks`
    f = F.log_filterbank(x, n_frames=n_frames)  # (35964, 40); its speed: bench/bench_features.py
    energy = f.sum(axis=1)  # (n_frames,)
    found = [c - 3 + int(np.argmax(energy[c - 3:c + 4])) for c in clicks]
    assert found == clicks.tolist()  # frame k, not a neighbour, from the first minute to the last
    assert (f[clicks[0] + 3:clicks[1] - 3] == np.float32(np.log(F.LOG_FLOOR))).all()

    # an integer hop of 267 samples centres frame j at 267 j: the same clicks land ~0.9 frames early a minute
    hop267 = F._filterbank_at(x, np.arange(n_frames) * 267 - F.HALF_WINDOW).sum(axis=1)  # (n_frames,)
    drift = [c - (int(np.argmax(hop267[c - 15:c + 3])) + c - 15) for c in clicks]
    assert drift == np.rint(clicks * (267 - 16016 / 60) / 267).astype(int).tolist()  # 0.067 samples a frame
    assert drift[0] == 0 and drift[-1] == 9  # about 9 frames (0.15 s) wrong after 10 minutes


@pytest.mark.parametrize("sr", [44100, 48000])
def test_resampled_tone_matches_16k(sr):
    def tones(rate):
        t = np.arange(int(3.0 * rate)) / rate
        return (0.3 * np.sin(2 * np.pi * 440 * t) + 0.1 * np.sin(2 * np.pi * 2500 * t)).astype(np.float32)

    ref = F.log_filterbank(tones(SR))  # (n, 40)
    got = F.log_filterbank(tones(sr), sr=sr)
    assert got.shape == ref.shape
    inner = slice(2, None)  # frames 0-1 hold the tones' step at t = 0, band-limited differently at each rate
    loud = ref[inner] > ref[inner].max() - 10  # bands within 43 dB of the loudest
    assert np.abs(got[inner] - ref[inner])[loud].max() < 1e-2  # measured 0.0025 (filter passband ripple)
    assert np.abs(got[inner] - ref[inner]).mean() < 5e-3


def test_integer_samples_are_scaled_like_soundfile():
    x = _signal(1.0)
    pcm16 = np.clip(np.rint(x * 32768), -32768, 32767).astype(np.int16)
    np.testing.assert_allclose(F.log_filterbank(pcm16), F.log_filterbank(pcm16 / 32768.0), atol=1e-5)
    pcm32 = pcm16.astype(np.int32) * 65536
    np.testing.assert_allclose(F.log_filterbank(pcm32), F.log_filterbank(pcm16), atol=1e-5)


def test_n_frames_gives_exactly_the_session_frames():
    x = _signal(2.0)
    kept = x.copy()
    full = F.log_filterbank(x)
    assert np.array_equal(x, kept)  # the input is not touched
    assert F.log_filterbank(x, n_frames=50).shape == (50, 40)
    np.testing.assert_array_equal(F.log_filterbank(x, n_frames=50), full[:50])  # frames never depend on n_frames
    assert F.log_filterbank(x.astype(np.float64)).dtype == np.float32


def test_bad_input_errors_name_the_source():
    x = _signal(1.0)
    cases = [(x[:533], "shorter than one analysis window"), (np.where(np.arange(len(x)) == 7, np.nan, x), "NaN"),
             (np.stack([x, x], 1), "shape"), (np.full(len(x), np.inf, np.float32), "inf")]
    for bad, words in cases:
        with pytest.raises(HeadposeError, match=words) as e:
            F.log_filterbank(bad, source="s001/audio_A.wav")
        assert str(e.value).startswith("s001/audio_A.wav: ") and "\n" not in str(e.value)
    with pytest.raises(HeadposeError, match="fewer than the 60 frames"):
        F.log_filterbank(x, n_frames=60, source="a.wav")
    with pytest.raises(HeadposeError, match="at least 1"):
        F.log_filterbank(x, n_frames=0)
    with pytest.raises(HeadposeError, match="sample rate"):
        F.log_filterbank(x, sr=0)


def test_feature_norm_fits_streams_and_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    parts = [rng.normal(rng.normal(size=40), 2.0, size=(n, 40)).astype(np.float32) for n in (700, 1, 3000)]
    parts[0][:, 5] = -23.0  # a band constant over the training data
    norm = F.FeatureNorm.fit(iter(parts))
    allf = np.concatenate(parts).astype(np.float64)  # (3701, 40)
    np.testing.assert_allclose(norm.mean, allf.mean(0), atol=1e-10)
    np.testing.assert_allclose(norm.std, np.maximum(allf.std(0), F.STD_FLOOR), rtol=1e-10)
    z = norm.apply(np.concatenate(parts))  # (3701, 40)
    assert z.dtype == np.float32 and np.abs(z.mean(0)).max() < 1e-5 and np.abs(z[:, 6].std() - 1) < 1e-5
    np.testing.assert_allclose(norm.invert(z), allf, atol=1e-4)
    norm.save(tmp_path / "feature_norm.json")
    back = F.FeatureNorm.load(tmp_path / "feature_norm.json")
    assert np.array_equal(back.mean, norm.mean) and np.array_equal(back.std, norm.std) and back.n_frames == 3701


def test_feature_norm_errors(tmp_path):
    with pytest.raises(HeadposeError, match="zero frames"):
        F.FeatureNorm.fit([])
    with pytest.raises(HeadposeError, match="shape"):
        F.FeatureNorm.fit([np.zeros((5, 39))])
    with pytest.raises(HeadposeError, match="does not exist"):
        F.FeatureNorm.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(HeadposeError, match="bad.json: cannot read"):
        F.FeatureNorm.load(tmp_path / "bad.json")
    F.FeatureNorm.fit([np.ones((3, 40))]).save(tmp_path / "old.json")
    doc = json.loads((tmp_path / "old.json").read_text())
    doc["settings"]["n_fft"] = 512
    (tmp_path / "old.json").write_text(json.dumps(doc))
    with pytest.raises(HeadposeError, match="other settings"):
        F.FeatureNorm.load(tmp_path / "old.json")
