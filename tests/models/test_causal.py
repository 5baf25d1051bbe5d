"""The causal LSTM: it never reads past its look-ahead, and its windows target frame s - L with a warm state."""

import numpy as np
import pytest
import torch

from headpose_lib.models import causal
from headpose_lib.models.causal import CausalConfig, CausalLSTM
from headpose_lib.models.windows import Sequences, WindowConfig


def test_shapes_and_config_round_trip():
    model = CausalLSTM(CausalConfig(n_hidden=8, lookahead=3))
    assert model(torch.randn(2, 29, 40)).shape == (2, 29, 1, 3)
    assert CausalLSTM(CausalConfig(**model.model_config())).config == model.config


@pytest.mark.parametrize("L", [-1, 61, 2.0, True])
def test_a_lookahead_out_of_range_is_refused(L):
    with pytest.raises(ValueError, match="lookahead"):
        CausalConfig(lookahead=L)


@pytest.mark.parametrize("L", [0, 3])
def test_frame_t_depends_on_the_audio_up_to_t_plus_L_and_no_further(L):
    torch.manual_seed(0)
    model = CausalLSTM(CausalConfig(n_hidden=8, n_layers=2, lookahead=L))
    feats = np.random.default_rng(0).standard_normal((40, 40)).astype(np.float32)
    base = causal.predict_utterance(model, feats)  # (40, 3)
    later = feats.copy()
    later[20 + L + 1:] += 1.0  # everything after frame 20's look-ahead
    assert np.abs(causal.predict_utterance(model, later)[:21] - base[:21]).max() == 0.0
    at = feats.copy()
    at[20 + L] += 1.0  # the last feature frame 20 may read
    assert np.abs(causal.predict_utterance(model, at)[20] - base[20]).max() > 1e-5


def _seqs(lengths):
    r = np.random.default_rng(1)
    return Sequences("speaker", [(r.standard_normal((T, 40)).astype(np.float32),
                                  np.arange(T * 3, dtype=np.float32).reshape(T, 3), None) for T in lengths])


@pytest.mark.parametrize("L", [0, 6])
def test_windows_target_frame_s_minus_L_and_cover_every_frame_past_the_burn_in(L):
    cfg = WindowConfig(n_steps=32, span_k=1, hop=8)
    seqs = _seqs([100, 20])
    ws = causal.window_set(seqs, cfg, L, burn_in=8)
    assert ws.x.shape[1:] == (32, 40) and ws.y.shape[1:] == (32, 1, 3) and ws.mask.shape[1:] == (32, 1)
    for i, (_, motion, _) in enumerate(seqs):
        seen = np.zeros(len(motion), int)
        for w in np.flatnonzero(ws.utt_index.numpy() == i):
            start = int(ws.starts[w])
            for s in np.flatnonzero(ws.mask[w, :, 0].numpy()):
                frame = start + s - L
                assert 0 <= frame < len(motion)
                assert np.array_equal(ws.y[w, s, 0].numpy(), motion[frame])
                assert start == 0 or s >= 8  # a window from inside the utterance counts only after its burn-in
                seen[frame] += 1
        assert (seen > 0).all()  # every frame is a target somewhere


def test_a_burn_in_that_would_leave_frames_untargeted_is_refused():
    with pytest.raises(ValueError, match="burn_in"):
        causal.window_set(_seqs([100]), WindowConfig(n_steps=32, span_k=1, hop=8), 0, burn_in=25)
    with pytest.raises(ValueError, match="span_k"):
        causal.window_set(_seqs([100]), WindowConfig(n_steps=32, span_k=3, hop=8), 0)
