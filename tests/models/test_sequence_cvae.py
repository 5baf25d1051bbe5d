"""Our sequence CVAE: latents per segment, their AR(1) prior, the frozen mean path, the objective and sampling."""

import numpy as np
import pytest
import torch

from headpose_lib.core.errors import HeadposeError
from headpose_lib.models import sequence_cvae as sc
from headpose_lib.models.blstm import BLSTM, BLSTMConfig
from headpose_lib.models.windows import WindowConfig
from headpose_lib.training import cache
from headpose_lib.training.protocol import TrainConfig
from headpose_lib.training.sequence_cvae import ensure_sequence_cvae

CFG = sc.SequenceCVAEConfig(segment=4, n_hidden=8, n_layers=1, n_encoder_hidden=8, span_k=5, mean_hidden=8, mean_layers=1)
WCFG = WindowConfig(n_steps=32, span_k=5, hop=16)


def _model(cfg=CFG, seed=0):
    torch.manual_seed(seed)
    return sc.SequenceCVAE(cfg).eval()


def test_segments_and_step_weights():
    assert sc.segment_index(10, 4).tolist() == [0, 0, 0, 0, 1, 1, 1, 1, 2, 2]
    assert sc.segment_index(6, 4, phase=3).tolist() == [0, 1, 1, 1, 1, 2]
    held = sc.step_weights(10, 4, interpolate=False)
    assert held.shape == (10, 3) and torch.equal(held.argmax(1), sc.segment_index(10, 4))
    lin = sc.step_weights(12, 4)  # centres at frames 1.5, 5.5, 9.5
    torch.testing.assert_close(lin.sum(1), torch.ones(12))
    assert lin[0, 0] == 1 and lin[11, 2] == 1, "held at the first and last centres"
    torch.testing.assert_close(lin[3], torch.tensor([0.625, 0.375, 0.0]))  # 1.5 of the 4 frames to the next centre
    with pytest.raises(ValueError, match="segment"):
        sc.SequenceCVAEConfig(segment=0)


def test_shapes_and_one_latent_per_segment():
    m = _model()
    x, motion, valid = torch.randn(2, 32, 40), torch.randn(2, 32, 3), torch.ones(2, 32, dtype=torch.bool)
    pred, mu, lv, z = m(x, motion, valid, phase=1)
    assert pred.shape == (2, 32, 5, 3) and mu.shape == lv.shape == z.shape == (2, 9, 3)  # (32 + 1) / 4 segments
    assert m.encoder.input_size == 3 and m.decoder.input_size == 40 + 3


def test_the_mean_path_is_a_frozen_blstm_that_the_latent_adds_to():
    m = _model()
    assert isinstance(m.mean, BLSTM) and not any(p.requires_grad for p in m.mean.parameters())
    x = torch.randn(2, 32, 40)
    zero = torch.zeros(2, 32, 3)
    with torch.no_grad():
        m.head.weight.zero_(), m.head.bias.zero_()  # a residual path that adds nothing
        torch.testing.assert_close(m.decode(x, zero), m.mean(x))
    bare = _model(sc.SequenceCVAEConfig(segment=4, n_hidden=8, n_layers=1, n_encoder_hidden=8, span_k=5))
    assert bare.mean is None


def test_kl_against_the_ar1_prior_matches_the_closed_form():
    m = _model()
    with torch.no_grad():
        m.rho_logit.fill_(0.0)  # rho = 1/2
    mu = torch.tensor([[[1.0, 0.0, 0.0], [0.5, 0.0, 1.0]]])  # (1, 2 segments, 3)
    lv = torch.zeros_like(mu)
    z = torch.tensor([[[1.0, 2.0, 0.0], [0.0, 0.0, 0.0]]])
    kl = m.kl(mu, lv, z)
    # segment 0 against N(0, 1); segment 1 against N(rho z_0, 1 - rho^2) = N((0.5, 1, 0), 0.75)
    first = 0.5 * mu[0, 0] ** 2
    second = 0.5 * ((1 + (mu[0, 1] - torch.tensor([0.5, 1.0, 0.0])) ** 2) / 0.75 - 1 + np.log(0.75))
    torch.testing.assert_close(kl[0, 0], first)
    torch.testing.assert_close(kl[0, 1], second)
    assert torch.equal(_model(sc.SequenceCVAEConfig(ar_prior=False)).rho(), torch.zeros(3))


def test_loss_is_the_gaussian_likelihood_plus_beta_kl():
    m = _model()
    x, y = torch.randn(3, 32, 40), torch.randn(3, 32, 5, 3)
    mask = torch.rand(3, 32, 5) > 0.2
    torch.manual_seed(7)
    out = sc.make_loss(beta=0.5)(m, (x, y, mask))
    torch.manual_seed(7)
    phase = int(torch.randint(4, ()))
    pred, mu, lv, z = m(x, y[:, :, 2] * mask[:, :, 2, None], mask[:, :, 2], phase)
    ls = m.log_sigma
    nll = ((((pred - y) ** 2) * torch.exp(-2 * ls) / 2 + ls) * mask[..., None]).sum((1, 2, 3)) / 5
    torch.testing.assert_close(out["loss"], (nll + 0.5 * m.kl(mu, lv, z).sum((1, 2))).mean())
    assert out["kl"].shape == (3,)
    out["loss"].backward()
    assert m.log_sigma.grad is not None and m.rho_logit.grad is not None and m.mean.head.weight.grad is None


def test_prior_draws_are_stationary_ar1_and_reproducible():
    m = _model(sc.SequenceCVAEConfig(segment=1))
    with torch.no_grad():
        m.rho_logit.copy_(torch.logit(torch.tensor([0.9, 0.5, 0.1])))
    z = sc.draw_z(400, 200, m, seed=3)  # (400, 200, 3), one segment per frame
    assert torch.equal(z, sc.draw_z(400, 200, m, seed=3)) and not torch.equal(z, sc.draw_z(400, 200, m, seed=4))
    np.testing.assert_allclose(z.std((0, 1)).numpy(), 1.0, atol=0.08)  # N(0, 1) at every step
    lag1 = [np.corrcoef(z[:, :-1, d].ravel(), z[:, 1:, d].ravel())[0, 1] for d in range(3)]
    np.testing.assert_allclose(lag1, [0.9, 0.5, 0.1], atol=0.03)


def test_sampling_is_reproducible_and_differs_between_samples():
    m = _model()
    feats = np.random.default_rng(0).standard_normal((100, 40)).astype(np.float32)
    a, z = sc.sample_utterance(m, feats, WCFG, n_samples=3, seed=5)
    b, _ = sc.sample_utterance(m, feats, WCFG, n_samples=3, seed=5)
    assert a.shape == (3, 100, 3) and z.shape == (3, 100, 3) and np.array_equal(a, b)
    assert not np.allclose(a[0], a[1]), "each sample has its own latent sequence"
    again, _ = sc.sample_utterance(m, feats, WCFG, z=z[1:2])
    np.testing.assert_allclose(again[0], a[1], atol=1e-6)
    with pytest.raises(ValueError, match="latent sequences"):
        sc.sample_utterance(m, feats, WCFG, z=torch.zeros(1, 99, 3))


def test_trained_through_the_cache_with_its_blstm(tiny_corpus):
    tcfg = TrainConfig(patience=1, max_epochs=1, seed=0)
    bl = cache.ensure_blstm(tiny_corpus, "speaker_AB", WCFG, BLSTMConfig(n_hidden=8, n_layers=1, span_k=5), tcfg, 64, False)
    model, ckpt = ensure_sequence_cvae(tiny_corpus, "speaker_AB", WCFG, CFG, tcfg, 64, mean=bl, progress=False)
    for name, p in model.mean.state_dict().items():  # the mean path is the BLSTM, untouched by training
        torch.testing.assert_close(p, bl[0].state_dict()[name])
    assert ckpt["extra"]["mean"] in bl[1]["path"] and ckpt["model_class"] == "SequenceCVAE"
    again, ckpt2 = cache.load_model(ckpt["path"])
    assert ckpt2["val_loss"] == ckpt["val_loss"] and isinstance(again, sc.SequenceCVAE)
    with pytest.raises(HeadposeError, match="needs its trained BLSTM"):
        ensure_sequence_cvae(tiny_corpus, "speaker_AB", WCFG, CFG, tcfg, 64, progress=False)
