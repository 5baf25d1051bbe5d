"""Windows and centred span targets, their masks, seeded batching and the mean reconstruction of Figure 5."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from headpose_lib.corpus.load import Utterance
from headpose_lib.models.windows import (
    Sequences,
    WindowConfig,
    WindowSet,
    gather_windows,
    load_sequences,
    masked_mse,
    predict_utterance,
    reconstruct,
    span_frames,
    window_starts,
)

CFG = WindowConfig(n_steps=29, span_k=5, hop=10)  # small for testing efficiency
EVEN = WindowConfig(n_steps=29, span_k=4, hop=7)   # even k: offsets -1..2, one more frame ahead than behind


def _seqs(lengths, seed=0, role="speaker") -> Sequences:
    """Random features and motion for utterances of the given lengths."""
    g = np.random.default_rng(seed)
    items = [(g.standard_normal((n, 40)).astype(np.float32), g.standard_normal((n, 3)).astype(np.float32),
              Utterance(f"u{i}", "s0", "A", 0, n)) for i, n in enumerate(lengths)]
    return Sequences(role, items)


def _perfect(motion, starts, cfg) -> np.ndarray:
    """Span predictions equal to the true frames (clipped at the ends, where they are masked), (W, n, k, 3)."""
    _, targets, _ = span_frames(starts, len(motion), cfg)
    return motion[np.clip(targets, 0, len(motion) - 1)]


def test_offsets_are_centred():
    assert WindowConfig(span_k=9).offsets().tolist() == [-4, -3, -2, -1, 0, 1, 2, 3, 4]
    assert WindowConfig(span_k=4).offsets().tolist() == [-1, 0, 1, 2]
    assert WindowConfig(span_k=1).offsets().tolist() == [0]
    assert WindowConfig(n_steps=64).train_hop == 32 and WindowConfig(hop=5).train_hop == 5


@pytest.mark.parametrize("kwargs, word", [({"n_steps": 28}, "n_steps"), ({"n_steps": 130}, "n_steps"),
                                          ({"span_k": 0}, "span_k"), ({"span_k": 30}, "span_k"),
                                          ({"hop": 0}, "hop"), ({"n_steps": 29, "hop": 30}, "hop"),
                                          ({"n_steps": 64.0}, "n_steps")])
def test_ranges_are_validated(kwargs, word):
    with pytest.raises(ValueError, match=word):
        WindowConfig(**kwargs)
    WindowConfig(n_steps=29, span_k=1), WindowConfig(n_steps=129, span_k=29, hop=129)  # the ends are allowed


@pytest.mark.parametrize("cfg", [CFG, EVEN])
def test_targets_line_up_with_the_centred_span(cfg):
    seqs = _seqs([100, 29, 45])
    ws = WindowSet.build(seqs, cfg)
    assert ws.x.shape == (len(ws), 29, 40) and ws.y.shape == (len(ws), 29, cfg.span_k, 3)
    assert ws.mask.shape == (len(ws), 29, cfg.span_k) and ws.mask.dtype == torch.bool and ws.x.is_contiguous()
    for i in range(len(ws)):
        features, motion, _ = seqs[int(ws.utt_index[i])]
        s = int(ws.starts[i])
        np.testing.assert_array_equal(ws.x[i].numpy(), features[s:s + 29])
        for t in range(29):
            for j, o in enumerate(cfg.offsets()):
                f = s + t + o
                if ws.mask[i, t, j]:
                    np.testing.assert_array_equal(ws.y[i, t, j].numpy(), motion[f])  # y[i, t, j] = motion[s + t + o_j]
                else:
                    assert ws.y[i, t, j].abs().sum() == 0


def test_masks_are_false_exactly_outside_the_utterance():
    seqs = _seqs([100, 20])  # the second is shorter than one window: padded
    ws = WindowSet.build(seqs, CFG)
    for i in range(len(ws)):
        n_frames, s = len(seqs[int(ws.utt_index[i])][1]), int(ws.starts[i])
        t = np.arange(29)[:, None]
        f = s + t + CFG.offsets()  # (n, k) target frames
        expected = (s + t < n_frames) & (f >= 0) & (f < n_frames)
        np.testing.assert_array_equal(ws.mask[i].numpy(), expected)
    short = int(np.flatnonzero(ws.utt_index.numpy() == 1)[0])
    assert ws.starts[short] == 0 and not ws.mask[short, 20:].any() and ws.x[short, 20:].abs().sum() == 0
    assert ws.mask[short, 2:18].all()  # the interior of a short utterance has every span
    # a span that reaches past the window's edge but stays inside the utterance is a real target
    mid = int(np.flatnonzero((ws.utt_index.numpy() == 0) & (ws.starts.numpy() == 10))[0])
    assert ws.mask[mid, 0].all() and ws.mask[mid, -1].all()


@pytest.mark.parametrize("cfg", [CFG, EVEN, WindowConfig(n_steps=29, span_k=1, hop=29)])
@pytest.mark.parametrize("n_frames", [20, 29, 87, 100])
def test_perfect_predictions_reconstruct_the_truth_exactly(cfg, n_frames):
    motion = np.random.default_rng(1).standard_normal((n_frames, 3)).astype(np.float32)
    starts = window_starts(n_frames, cfg)
    mean, count, every = reconstruct(_perfect(motion, starts, cfg), starts, n_frames, cfg)
    np.testing.assert_array_equal(mean, motion)  # exactly: a mean of equal values
    assert every.shape == (n_frames, count.max(), 3)
    filled = ~np.isnan(every[..., 0])
    np.testing.assert_array_equal(filled.sum(1), count)
    np.testing.assert_array_equal(np.where(filled[..., None], every, 0), np.where(filled[..., None], motion[:, None], 0))


def test_counts_are_k_in_the_interior_without_overlap():
    for cfg in (CFG, EVEN):
        k, n_frames = cfg.span_k, 3 * 29
        starts = window_starts(n_frames, cfg, hop=29)  # three windows side by side
        assert starts.tolist() == [0, 29, 58]
        _, count, _ = reconstruct(np.zeros((3, 29, k, 3)), starts, n_frames, cfg)
        interior = slice(k // 2, n_frames - (k - 1) // 2)  # frames f with steps f - o_j inside for every j
        assert (count[interior] == k).all() and (count < k).sum() == k - 1 and count.min() >= 1


def test_constant_window_predictions_average_by_their_counts():
    cfg, n_frames = EVEN, 61
    starts = window_starts(n_frames, cfg)  # overlapping windows
    c = np.arange(1.0, len(starts) + 1)[:, None] * np.array([1.0, -2.0, 0.5])  # (W, 3)
    pred = np.broadcast_to(c[:, None, None, :], (len(starts), 29, 4, 3)).astype(np.float32)
    mean, count, _ = reconstruct(pred, starts, n_frames, cfg)
    num, den = np.zeros((n_frames, 3)), np.zeros(n_frames)
    for w, s in enumerate(starts):  # brute force: every prediction that lands, one by one
        for t in range(29):
            for o in cfg.offsets():
                if s + t < n_frames and 0 <= s + t + o < n_frames:
                    num[s + t + o] += c[w]
                    den[s + t + o] += 1
    np.testing.assert_array_equal(count, den)
    np.testing.assert_allclose(mean, num / den[:, None], rtol=1e-6)


@pytest.mark.parametrize("n_frames", [1, 5, 28, 29, 30, 31, 58, 59, 60, 100, 257])
@pytest.mark.parametrize("hop", [1, 7, 14, 29])
def test_window_starts_cover_every_frame(n_frames, hop):
    starts = window_starts(n_frames, CFG, hop)
    covered = np.zeros(max(n_frames, 29), bool)
    for s in starts:
        covered[s:s + 29] = True
    assert covered[:n_frames].all()
    assert starts[0] == 0 and starts[-1] == max(n_frames - 29, 0) and (np.diff(starts) <= hop).all()
    assert (np.diff(starts) > 0).all() and starts.dtype == np.int64
    with pytest.raises(ValueError, match="hop"):
        window_starts(n_frames, CFG, 30)


def test_seeded_batching_is_deterministic():
    ws = WindowSet.build(_seqs([100, 60, 45, 29]), CFG)

    def epoch(seed):
        g = torch.Generator().manual_seed(seed)
        return [b for b in ws.batches(4, shuffle=True, generator=g)]

    a, b, c = epoch(7), epoch(7), epoch(8)
    assert all(torch.equal(p, q) for ba, bb in zip(a, b) for p, q in zip(ba, bb))
    assert not all(torch.equal(ba[0], bc[0]) for ba, bc in zip(a, c))
    assert len(a) == ws.n_batches(4) and sum(len(x) for x, _, _ in a) == len(ws)
    seen = torch.cat([x for x, _, _ in a]).sum(dim=(1, 2))
    assert torch.equal(seen.sort().values, ws.x.sum(dim=(1, 2)).sort().values)  # each window exactly once
    plain = list(ws.batches(4, shuffle=False, drop_last=True))
    assert len(plain) == len(ws) // 4 and torch.equal(plain[1][1], ws.y[4:8])


def test_masked_mse_ignores_masked_entries():
    g = torch.Generator().manual_seed(0)
    pred = torch.randn(2, 29, 5, 3, generator=g, requires_grad=True)
    y, mask = torch.randn(2, 29, 5, 3, generator=g), torch.rand(2, 29, 5, generator=g) > 0.3
    loss = masked_mse(pred, y, mask)
    expected = ((pred - y)[mask] ** 2).mean()
    torch.testing.assert_close(loss, expected)
    loss.backward()
    assert (pred.grad[~mask] == 0).all()
    y2 = torch.where(mask.unsqueeze(-1), y, torch.full_like(y, 1e6))  # garbage where masked changes nothing
    torch.testing.assert_close(masked_mse(pred, y2, mask), expected)
    assert masked_mse(pred, y, torch.zeros_like(mask)).item() == 0.0


class _Oracle(torch.nn.Module):
    """Reads the frame index from feature 0 and predicts motion = (f, 2f, -f) for every frame of its span."""

    def __init__(self, cfg):
        super().__init__()
        self.offsets = torch.from_numpy(cfg.offsets()).float()
        self.calls = []

    def forward(self, x):
        self.calls.append((x.shape[0], torch.is_grad_enabled(), self.training))
        f = x[:, :, 0, None] + self.offsets  # (batch, n, k)
        return torch.stack([f, 2 * f, -f], -1)  # (batch, n, k, 3)


@pytest.mark.parametrize("n_frames", [17, 29, 100])
def test_predict_utterance_rebuilds_an_oracle_trajectory(n_frames):
    features = np.zeros((n_frames, 40), np.float32)
    features[:, 0] = np.arange(n_frames)
    model = _Oracle(EVEN).train()
    mean, extra = predict_utterance(model, features, EVEN, hop=5, batch_size=3)
    f = np.arange(n_frames, dtype=np.float32)
    np.testing.assert_array_equal(mean, np.stack([f, 2 * f, -f], 1))
    assert extra["span_pred"].shape == (len(extra["starts"]), 29, 4, 3) and extra["count"].min() >= 1
    assert all(b <= 3 and not grad and not training for b, grad, training in model.calls)
    assert model.training  # put back as it was


def test_predict_utterance_checks_the_model_output():
    with pytest.raises(ValueError, match="model returned"):
        predict_utterance(lambda x: torch.zeros(x.shape[0], 29, 3, 3), np.zeros((40, 40), np.float32), CFG)


def test_gather_windows_pads_short_utterances():
    x = gather_windows(np.ones((10, 40), np.float32), np.zeros(1, np.int64), CFG)
    assert x.shape == (1, 29, 40) and x[0, :10].min() == 1 and x[0, 10:].max() == 0


def test_load_sequences_on_a_corpus(tiny_corpus):
    from headpose_lib.corpus.prepare import ensure_splits, load_prepared
    from headpose_lib.features.store import ensure_features
    store, prepared = ensure_features(tiny_corpus), load_prepared(tiny_corpus)
    utts = ensure_splits(tiny_corpus).of("train")[:4]
    for role in ("speaker", "listener"):
        seqs = load_sequences(store, prepared, utts, role)
        assert len(seqs) == 4 and seqs.role == role and seqs.n_frames == sum(u.n_frames for u in utts)
        for (features, motion, u), utt in zip(seqs, utts):
            assert u == utt and features.dtype == motion.dtype == np.float32
            np.testing.assert_array_equal(features, store.utterance(u))
            np.testing.assert_array_equal(motion, prepared.track(u, role).astype(np.float32))
    ws = WindowSet.build(seqs, WindowConfig(n_steps=29, span_k=3))
    assert len(ws) >= 4 and ws.nbytes == ws.x.nbytes + ws.y.nbytes + ws.mask.nbytes
    with pytest.raises(ValueError, match="role"):
        load_sequences(store, prepared, utts, "actor")
