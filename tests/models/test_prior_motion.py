"""The prior-motion BLSTM (Figure 3): its inputs, its training windows and its recursive rollout."""

import numpy as np
import pytest
import torch

from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.features.store import ensure_features
from headpose_lib.models import prior_motion as pm
from headpose_lib.models.windows import WindowConfig, window_starts
from headpose_lib.training import cache
from headpose_lib.training.protocol import TrainConfig

CFG = pm.PriorMotionConfig(n_hidden=8, n_layers=1, n_motion_hidden=4)


def _model(seed=0):
    torch.manual_seed(seed)
    return pm.PriorMotionBLSTM(CFG).eval()


def test_output_shape_and_the_prior_changes_every_step():
    m = _model()
    x, prior = torch.randn(2, 40, 40), torch.randn(2, 45, 3)
    y = m(x, prior)
    assert y.shape == (2, 40, 3)
    moved = m(x, prior + 1.0)
    assert (moved - y).abs().amax(-1).min() > 0, "the repeated final state reaches every output step"
    assert pm.PriorMotionBLSTM(pm.PriorMotionConfig(**m.model_config())).config == CFG


def test_prior_frames_edge_pad_before_the_session():
    track = np.arange(30, dtype=np.float32)[:, None].repeat(3, 1)  # (30, 3)
    p = pm.prior_frames(track, 3, 5)
    assert p[:, 0].tolist() == [0, 0, 0, 1, 2]
    assert pm.prior_frames(track, 20, 5)[:, 0].tolist() == [15, 16, 17, 18, 19]


def _fake_run(T, n, hop, true=None):
    m = _model()
    feats = np.random.default_rng(0).normal(size=(T, 40)).astype(np.float32)
    seed = np.random.default_rng(1).normal(size=(45, 3)).astype(np.float32)
    return m, feats, seed, pm.rollout(m, feats, seed, n, hop, true)


@pytest.mark.parametrize("T,n,hop", [(20, 32, None), (32, 32, 16), (100, 32, 16), (101, 32, 7), (300, 64, 32)])
def test_rollout_covers_the_utterance_and_feeds_back_its_own_output(T, n, hop):
    m, feats, seed, (out, info) = _fake_run(T, n, hop)
    assert out.shape == (T, 3) and np.isfinite(out).all()
    history = np.concatenate([seed, out])
    for start, prior in zip(info["starts"], info["priors"]):
        np.testing.assert_array_equal(prior, history[start:start + 45])  # the P frames before the window
    assert np.array_equal(info["priors"][0], seed)
    if len(info["starts"]) > 1:  # a later window's prior includes the model's own committed output
        assert info["starts"][1] > 0 and not np.array_equal(info["priors"][1], seed)


def test_teacher_forced_rollout_reads_the_truth_instead():
    T = 120
    true = np.random.default_rng(5).normal(size=(T, 3)).astype(np.float32)
    m, feats, seed, (own, _) = _fake_run(T, 32, 16)
    forced, info = pm.rollout(m, feats, seed, 32, 16, true_motion=true)
    history = np.concatenate([seed, true])
    for start, prior in zip(info["starts"], info["priors"]):
        np.testing.assert_array_equal(prior, history[start:start + 45])
    np.testing.assert_allclose(forced[:16], own[:16])  # same seed, same first window
    assert not np.allclose(forced[16:], own[16:])


def test_windows_read_the_true_prior_and_skip_blocked_ones(tiny_corpus):
    prepared, store = ensure_prepared(tiny_corpus), ensure_features(tiny_corpus)
    utts = ensure_splits(tiny_corpus).of("train")[:4]
    cfg = WindowConfig(n_steps=32, span_k=1, hop=16)
    ws = pm.PriorWindowSet.build(prepared, store, utts, "speaker", cfg)
    assert ws.x.shape[1:] == (32, 40) and ws.prior.shape[1:] == (45, 3) and ws.y.shape[1:] == (32, 3)
    u = utts[0]
    track = prepared.pose(u.session, u.speaker)
    np.testing.assert_allclose(ws.prior[1].numpy(), track[u.start_frame + 16 - 45:u.start_frame + 16], rtol=1e-6)
    np.testing.assert_allclose(ws.y[0].numpy(), track[u.start_frame:u.start_frame + 32], rtol=1e-6)
    blocked = pm.blocked_frames(prepared, [u])  # block the first utterance itself
    ws2 = pm.PriorWindowSet.build(prepared, store, utts[1:], "speaker", cfg, blocked=blocked)
    ws3 = pm.PriorWindowSet.build(prepared, store, utts[1:], "speaker", cfg)
    overlaps = any(v.session == u.session and v.start_frame - 45 < u.end_frame and v.end_frame > u.start_frame
                   for v in utts[1:])
    assert ws2.skipped == len(ws3) - len(ws2) and (ws2.skipped > 0) == overlaps
    everything = {(u.session, u.speaker): np.ones(len(track), bool)}
    with pytest.raises(ValueError, match="blocked"):
        pm.PriorWindowSet.build(prepared, store, [u], "speaker", cfg, blocked=everything)
    assert pm.seed_motion(prepared, u, "speaker", blocked=everything) is None
    np.testing.assert_array_equal(pm.seed_motion(prepared, u, "speaker"), pm.prior_frames(track, u.start_frame, 45))


def test_ensure_prior_motion_trains_once_and_caches(tiny_corpus, monkeypatch):
    from headpose_lib.training import protocol
    trained = []  # one entry per call of the training protocol
    monkeypatch.setattr(cache, "train", lambda *a, **k: trained.append(a[4]) or protocol.train(*a, **k))
    cfg, tcfg = WindowConfig(n_steps=32, span_k=1, hop=16), TrainConfig(max_epochs=1, seed=1)
    m1, ck1 = cache.ensure_prior_motion(tiny_corpus, "speaker_A", cfg, CFG, tcfg, 64, progress=False)
    assert len(trained) == 1
    m2, ck2 = cache.ensure_prior_motion(tiny_corpus, "speaker_A", cfg, CFG, tcfg, 64, progress=False)
    assert len(trained) == 1  # loaded, not trained again
    assert len(ck1["history"]) == 1 and ck2["extra"]["setup"] == "speaker_A" and ck2["extra"]["role"] == "speaker"
    for a, b in zip(m1.state_dict().values(), m2.state_dict().values()):
        assert torch.equal(a, b)
    assert ck2["extra"]["window"]["n_steps"] == 32


def _prior_leaks(prepared, ws, utterances, role, cfg, outside):
    """Windows of ws whose prior motion holds a frame of an utterance in `outside`, found from the intervals alone."""
    priors, n_prior = {np.asarray(p).tobytes() for p in ws.prior.numpy()}, ws.prior.shape[1]
    leaks = []
    for u in utterances:
        actor = u.speaker if role == "speaker" else u.listener
        track = prepared.pose(u.session, actor)
        for s in window_starts(u.n_frames, cfg):
            lo, hi = max(u.start_frame + s - n_prior, 0), u.start_frame + s  # the prior's frames [lo, hi)
            if pm.prior_frames(track, hi, n_prior).tobytes() not in priors:
                continue  # a window the set left out
            leaks += [(u.utt_id, s, v.utt_id) for v in outside if v.session == u.session
                      and v.start_frame < hi and lo < v.end_frame]
    return leaks


def test_the_cache_keeps_held_out_frames_out_of_the_prior_input(tiny_corpus, monkeypatch):
    built = []

    class Spy(pm.PriorWindowSet):
        @classmethod
        def build(cls, *args, **kwargs):
            built.append((args, kwargs, super().build(*args, **kwargs)))
            return built[-1][2]

    monkeypatch.setattr(cache, "PriorWindowSet", Spy)
    cfg = WindowConfig(n_steps=32, span_k=1, hop=16)
    cache.ensure_prior_motion(tiny_corpus, "listener_AB", cfg, CFG, TrainConfig(max_epochs=1, seed=7), 64,
                              progress=False)
    prepared, split = ensure_prepared(tiny_corpus), ensure_splits(tiny_corpus)
    assert len(built) == 2  # the training and the validation set
    leaks_without_guard = 0
    for name, (args, kwargs, ws) in zip(("train", "val"), built):
        utts = args[2]
        inside = {u.utt_id for u in split.of(name)}
        assert utts and {u.utt_id for u in utts} <= inside
        outside = [v for v in prepared.utterances(kept=False) if v.utt_id not in inside]  # other splits, removed ones
        assert _prior_leaks(prepared, ws, utts, "listener", cfg, outside) == [], f"held-out frames in {name} priors"
        unguarded = pm.PriorWindowSet.build(*args[:5], n_prior=CFG.n_prior)
        leaks_without_guard += len(_prior_leaks(prepared, unguarded, utts, "listener", cfg, outside))
    assert leaks_without_guard > 0, "this corpus has no prior that could leak: the check would prove nothing"


def test_an_invalid_frame_before_an_utterance_blocks_its_seed(corpus_copy):
    before = ensure_prepared(corpus_copy)
    u = next(v for v in before.utterances(role="speaker") if v.start_frame > pm.N_PRIOR)
    assert pm.seed_motion(before, u, "speaker", blocked=pm.removed_frames(before)) is not None
    session = next(s for s in load_corpus(corpus_copy).sessions if s.session_id == u.session)
    valid = np.ones(session.n_frames, bool)
    valid[u.start_frame - 1] = False  # the frame just before the utterance, outside its own track
    np.save(session.path("valid", u.speaker), valid)
    after = ensure_prepared(corpus_copy)  # the mask is part of the corpus: preparation reruns
    assert after.usable(u, "speaker")  # its own track is whole
    assert pm.seed_motion(after, u, "speaker", blocked=pm.removed_frames(after)) is None
    assert pm.held_out_frames(after, ensure_splits(corpus_copy), "train")[(u.session, u.speaker)][u.start_frame - 1]
