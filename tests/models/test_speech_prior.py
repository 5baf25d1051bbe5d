"""Our CVAE's speech prior: the codes it learns, its autoregressive Gaussian, its draws and its loss."""

from dataclasses import asdict

import numpy as np
import torch

from headpose_lib.models import sequence_cvae as sc
from headpose_lib.models import speech_prior as sp
from headpose_lib.models.windows import WindowConfig

CVAE = sc.SequenceCVAEConfig(segment=4, n_hidden=8, n_layers=1, n_encoder_hidden=8, span_k=5, mean_hidden=8, mean_layers=1)
CFG = sp.SpeechPriorConfig(cvae=asdict(CVAE), n_hidden=8)
WCFG = WindowConfig(n_steps=32, span_k=5, hop=16)


def _model(seed=0):
    torch.manual_seed(seed)
    return sp.SpeechPriorCVAE(CFG).eval()


def test_the_prior_is_autoregressive_over_the_segments():
    m = _model()
    x, z = torch.randn(2, 32, 40), torch.randn(2, 8, 3)  # 32 frames, 8 segments of 4
    mean, logvar = m(x, z)
    assert mean.shape == logvar.shape == (2, 8, 3)
    changed = z.clone()
    changed[:, 5] += 1.0  # z_5 may change only what comes after it
    mean2, logvar2 = m(x, changed)
    torch.testing.assert_close(mean2[:, :6], mean[:, :6])
    torch.testing.assert_close(logvar2[:, :6], logvar[:, :6])
    assert not torch.allclose(mean2[:, 6:], mean[:, 6:])
    assert not torch.allclose(m(torch.randn(2, 32, 40), z)[0], mean), "the prior does not read the speech"


def test_the_cvae_inside_is_frozen_and_only_the_prior_learns():
    m = _model()
    assert not any(p.requires_grad for p in m.cvae.parameters())
    assert all(p.requires_grad for name, p in m.named_parameters() if not name.startswith("cvae."))


def test_codes_are_the_encoders_means_of_whole_segments():
    m = _model()
    x, motion = torch.randn(2, 32, 40), torch.randn(2, 32, 3)
    real = torch.ones(2, 32, dtype=torch.bool)
    real[1, 22:] = False  # the second window ends inside segment 5
    mu, whole = sp.window_codes(m.cvae, x, motion, real)
    assert mu.shape == (2, 8, 3) and whole[0].all()
    assert whole[1].tolist() == [True] * 5 + [False] * 3
    left = (motion * real[..., None] - m.cvae.mean(x)[:, :, 2]) * real[..., None]  # less the mean path (offset 0 of k = 5)
    expect, _ = m.cvae.encode(left, sc.segment_index(32, 4))
    torch.testing.assert_close(mu, expect)


def test_utterance_codes_lie_on_the_utterances_time_line():
    m = _model()
    feats, track = np.random.default_rng(0).standard_normal((70, 40)), np.random.default_rng(1).standard_normal((70, 3))
    z = sp.utterance_codes(m.cvae, feats, track, WCFG)
    assert z.shape == (1, 70, 3)
    first = torch.from_numpy(feats[:32].astype(np.float32))[None]
    mu, _ = sp.window_codes(m.cvae, first, torch.from_numpy(track[:32].astype(np.float32))[None], torch.ones(1, 32, dtype=torch.bool))
    torch.testing.assert_close(z[0, :32], sc.step_weights(32, 4) @ mu[0])  # the first window's codes, interpolated
    short = sp.utterance_codes(m.cvae, feats[:10], track[:10], WCFG)  # shorter than one window: padded, cut to 10
    assert short.shape == (1, 10, 3) and torch.isfinite(short).all()


def test_draws_are_reproducible_and_follow_the_speech():
    m = _model()
    feats = np.random.default_rng(0).standard_normal((50, 40)).astype(np.float32)
    a, b = sp.draw_z(m, feats, 3, seed=4), sp.draw_z(m, feats, 3, seed=4)
    assert a.shape == (3, 50, 3) and torch.equal(a, b)
    assert not torch.equal(a, sp.draw_z(m, feats, 3, seed=5))
    assert not torch.allclose(a, sp.draw_z(m, feats[::-1].copy(), 3, seed=4)), "the draws ignore the speech"
    assert not torch.allclose(a[0], a[1]), "the samples of one call are all the same"
    out, z = sp.sample_utterance(m, feats, WCFG, 3, seed=4)
    assert out.shape == (3, 50, 3) and torch.equal(z, a)
    again = sc.sample_utterance(m.cvae, feats, WCFG, z=a)[0]
    np.testing.assert_array_equal(out, again)  # the CVAE decodes the prior's latents, nothing else changes


def test_the_loss_is_the_gaussian_likelihood_of_the_codes():
    m = _model()
    x, y = torch.randn(2, 32, 40), torch.randn(2, 32, 5, 3)
    mask = torch.ones(2, 32, 5, dtype=torch.bool)
    out = sp.loss(m, (x, y, mask))
    z, _ = sp.codes(m, x, y, mask)
    mean, logvar = m(x, z)
    expect = (0.5 * ((z - mean) ** 2 / logvar.exp() + logvar)).mean()  # every segment whole
    torch.testing.assert_close(out["loss"], expect)
    assert out["sd"].shape == (3,) and (out["sd"] > 0).all()
    out["loss"].backward()
    assert m.head.weight.grad is not None and all(p.grad is None for p in m.cvae.parameters())


def test_fitting_learns_the_codes_distribution():
    """On codes that swing with the speech, the fitted prior's likelihood beats that of a unit Gaussian."""
    torch.manual_seed(0)
    m = _model()
    x = torch.randn(16, 32, 40)
    z = torch.tanh(x[:, ::4, :3] * 3)  # each segment's code set by the speech at its start
    opt = torch.optim.Adam([p for p in m.parameters() if p.requires_grad], 1e-2)
    for _ in range(200):
        mean, logvar = m(x, z)
        nll = (0.5 * ((z - mean) ** 2 / logvar.exp() + logvar)).mean()
        opt.zero_grad()
        nll.backward()
        opt.step()
    assert nll.detach().item() < (0.5 * z ** 2).mean().item() - 0.5
