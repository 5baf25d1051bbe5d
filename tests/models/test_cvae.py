"""The CVAE (Figure 4): separate encoder heads, its objective, and reproducible sampling from z."""

import numpy as np
import pytest
import torch

from headpose_lib.corpus.prepare import ensure_splits
from headpose_lib.features.store import ensure_features
from headpose_lib.models import cvae
from headpose_lib.models.windows import WindowConfig
from headpose_lib.training import cache
from headpose_lib.training.protocol import TrainConfig

CFG = cvae.CVAEConfig(n_hidden=8, n_layers=1, n_encoder_hidden=8, span_k=5)
WCFG = WindowConfig(n_steps=32, span_k=5, hop=16)


def _model(seed=0):
    torch.manual_seed(seed)
    return cvae.CVAE(CFG).eval()


def test_mean_and_log_variance_are_separate_layers():
    m = _model()
    assert m.mu is not m.logvar
    assert m.mu.weight.data_ptr() != m.logvar.weight.data_ptr()
    motion = torch.randn(4, 32, 3)
    mu, lv = m.encode(motion)
    assert mu.shape == lv.shape == (4, 3) and not torch.allclose(mu, lv)
    with torch.no_grad():
        m.logvar.weight.add_(1.0)
    mu2, lv2 = m.encode(motion)
    assert torch.equal(mu, mu2) and not torch.allclose(lv, lv2), "the log variance has a head of its own"


def test_shapes_and_that_only_the_decoder_reads_audio():
    m = _model()
    x, motion = torch.randn(2, 32, 40), torch.randn(2, 32, 3)
    pred, mu, lv = m(x, motion)
    assert pred.shape == (2, 32, 5, 3) and mu.shape == (2, 3)
    assert m.encoder.input_size == 3 and m.decoder.input_size == 40 + 3


def test_kl_is_zero_at_the_prior_and_matches_the_closed_form():
    zero = torch.zeros(1, 3)
    assert torch.equal(cvae.kl_per_dim(zero, zero), torch.zeros(1, 3))
    mu, lv = torch.tensor([[1.0, 0.0, -2.0]]), torch.tensor([[0.0, np.log(4.0), 0.0]])
    expected = [0.5, 0.5 * (4 - 1 - np.log(4)), 2.0]
    np.testing.assert_allclose(cvae.kl_per_dim(mu, lv)[0].numpy(), expected, rtol=1e-6)


def test_loss_is_the_sum_of_reconstruction_and_kl():
    m = _model()
    x, y = torch.randn(3, 32, 40), torch.randn(3, 32, 5, 3)
    mask = torch.rand(3, 32, 5) > 0.2
    torch.manual_seed(7)
    out = cvae.make_loss(beta=0.5)(m, (x, y, mask))
    torch.manual_seed(7)
    pred, mu, lv = m(x, cvae.centre_motion(y, mask, 5))
    recon = (((pred - y) ** 2) * mask[..., None]).sum((1, 2, 3)) / 5
    expected = (recon + 0.5 * cvae.kl_per_dim(mu, lv).sum(1)).mean()
    torch.testing.assert_close(out["loss"], expected)
    assert out["kl"].shape == (3,)


def test_same_z_same_trajectory_and_different_z_different():
    m = _model()
    feats = np.random.default_rng(0).normal(size=(90, 40)).astype(np.float32)
    a, za = cvae.sample_utterance(m, feats, WCFG, 3, seed=4)
    b, zb = cvae.sample_utterance(m, feats, WCFG, 3, seed=4)
    assert a.shape == (3, 90, 3) and torch.equal(za, zb) and np.array_equal(a, b)
    assert np.abs(a[0] - a[1]).max() > 1e-4, "different z give different trajectories"
    c, _ = cvae.sample_utterance(m, feats, WCFG, z=za[:1])
    np.testing.assert_allclose(c[0], a[0], rtol=1e-5, atol=1e-6)
    eff = cvae.latent_effect(m, feats, WCFG, values=(-1.0, 0.0, 1.0))
    assert eff.shape == (3, 3, 90, 3)
    np.testing.assert_allclose(eff[0, 1], eff[2, 1], rtol=1e-5, atol=1e-6)  # z = 0 whichever dimension moves


def test_mismatched_span_is_refused(tiny_corpus):
    with pytest.raises(ValueError, match="span_k"):
        cache.ensure_cvae(tiny_corpus, "speaker_AB", WindowConfig(n_steps=32, span_k=9), CFG, TrainConfig(max_epochs=1))


def test_ensure_cvae_records_kl_per_dimension(tiny_corpus):
    m, ck = cache.ensure_cvae(tiny_corpus, "listener_AB", WCFG, CFG, TrainConfig(max_epochs=2, seed=2), 64,
                             progress=False)
    h = ck["history"]
    assert len(h) == 2 and len(h[-1]["train"]["kl"]) == 3 and np.isfinite(h[-1]["val"]["mse"])
    assert ck["extra"]["role"] == "listener" and ck["extra"]["beta"] == 1.0
    u = ensure_splits(tiny_corpus).of("test")[0]
    s, _ = cvae.sample_utterance(m, ensure_features(tiny_corpus).utterance(u), WCFG, 2, seed=0)
    assert s.shape == (2, u.n_frames, 3) and np.isfinite(s).all()
