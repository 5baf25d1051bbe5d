"""Streaming features: any chunking gives the offline log filterbank exactly, each frame as soon as it is determined."""

import numpy as np
import pytest

from headpose_lib.core.errors import HeadposeError
from headpose_lib.features.filterbank import HALF_WINDOW, frame_instants, log_filterbank
from headpose_lib.features.streaming import StreamingFilterbank


@pytest.fixture(scope="module")
def audio():
    return (0.1 * np.random.default_rng(0).standard_normal(16000 * 2 + 123)).astype(np.float32)


def stream(x, sizes):
    s, out, i, j = StreamingFilterbank(), [], 0, 0
    while i < len(x):
        n = sizes[j % len(sizes)]
        out.append(s.push(x[i:i + n]))
        i, j = i + n, j + 1
    out.append(s.finish())
    return np.concatenate(out), s


@pytest.mark.parametrize("sizes", [[160], [800], [1, 7, 333, 1000], [40000]])
def test_any_chunking_gives_the_offline_features(audio, sizes):
    got, s = stream(audio, sizes)
    want = log_filterbank(audio)
    assert got.shape == want.shape and np.array_equal(got, want)
    assert len(s.buffer) < 600  # only what later frames would need is kept


def test_a_frame_comes_out_with_the_sample_that_completes_its_window(audio):
    s_k = frame_instants(11)[-1]  # frame 10's instant
    s = StreamingFilterbank()
    assert len(s.push(audio[:s_k + HALF_WINDOW - 1])) == 10  # frame 10's window lacks its last sample
    assert len(s.push(audio[s_k + HALF_WINDOW - 1:s_k + HALF_WINDOW])) == 1


def test_bad_streams_are_refused_in_one_line(audio):
    s = StreamingFilterbank("mic")
    with pytest.raises(HeadposeError, match="mic: samples contain NaN"):
        s.push(np.array([0.0, np.nan], np.float32))
    short = StreamingFilterbank("mic")
    short.push(audio[:100])
    with pytest.raises(HeadposeError, match="shorter than one analysis window"):
        short.finish()
    done = StreamingFilterbank("mic")
    done.push(audio[:1000])
    done.finish()
    with pytest.raises(HeadposeError, match="after the end"):
        done.push(audio[:10])
