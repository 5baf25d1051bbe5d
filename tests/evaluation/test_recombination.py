"""The paper's recombination (windows side by side) against ours (overlapping windows) on delta statistics."""

import numpy as np
import pytest
import torch

from headpose_lib.core.errors import HeadposeError
from headpose_lib.evaluation import recombination
from headpose_lib.models.windows import WindowConfig

CFG = WindowConfig(n_steps=64, span_k=9, hop=8)


class _Spans(torch.nn.Module):
    """A stand-in model: for frame f it predicts sin(2 pi f / 50) plus a wobble of its own for every window."""

    def __init__(self, disagreement: float):
        super().__init__()
        self.disagreement = disagreement

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        frame = x[:, :, None, 0] + torch.as_tensor(CFG.offsets(), dtype=x.dtype)  # (B, n, k): band 0 holds the frame
        wobble = torch.sin(0.37 * x[:, :1, None, 0] + frame / 5)  # (B, n, k): the window's own, from its first frame
        y = torch.sin(2 * np.pi * frame / 50) + self.disagreement * wobble  # (B, n, k)
        return y[..., None].expand(-1, -1, -1, 3)  # (B, n, k, 3)


def _features(n_frames: int) -> np.ndarray:
    """Features (T, 40) whose band 0 is the frame index, so the stand-in knows where each window sits."""
    f = np.zeros((n_frames, 40), np.float32)
    f[:, 0] = np.arange(n_frames)
    return f


def test_overlapping_windows_smooth_more_than_the_papers():
    feats = [_features(n) for n in (300, 451, 640)]
    out = recombination.compare(_Spans(0.3), feats, CFG)
    assert out["paper per frame"]["max"] <= 2 * CFG.span_k  # 1 to k values, 2k where the last window overlaps
    windows = CFG.n_steps // CFG.hop  # ours: each frame inside n / hop windows, one more where the last is aligned
    assert windows * CFG.span_k <= out["ours per frame"]["max"] <= (windows + 1) * CFG.span_k
    assert out["ours per frame"]["mean"] > 4 * out["paper per frame"]["mean"]
    assert np.all(out["ratio"] < 1)  # windows that disagree: the mean of more of them is smoother
    mean, extra = recombination.paper_predict(_Spans(0.3), feats[0], CFG)
    assert mean.shape == (300, 3) and extra["starts"].tolist() == [0, 64, 128, 192, 236]  # the last aligned to the end
    reach = 236 - (CFG.span_k - 1) // 2  # the first frame the last window's spans reach
    assert extra["count"][:reach].max() == CFG.span_k and extra["count"][reach:].max() > CFG.span_k


def test_windows_that_agree_give_the_same_statistics_either_way():
    # negative control: every window predicts every frame alike, so how many are averaged changes nothing
    out = recombination.compare(_Spans(0.0), [_features(n) for n in (300, 451)], CFG)
    np.testing.assert_allclose(out["ratio"], 1.0, rtol=1e-4)
    with pytest.raises(HeadposeError, match="at least one utterance"):
        recombination.compare(_Spans(0.0), [], CFG)


def test_the_summary_rows_can_predict_the_papers_way(tiny_corpus):
    from headpose_lib.corpus.prepare import ensure_prepared
    from headpose_lib.evaluation import scoring
    models = {"BLSTM": {"speaker_A": _Spans(0.3)}, "prior motion": {}, "CVAE": {}, "window": CFG}
    f = _features(300)
    rows = {hop: scoring.model_predictor("BLSTM", models, ensure_prepared(tiny_corpus), hop=hop)("speaker_A")
            for hop in (None, CFG.hop)}
    np.testing.assert_array_equal(rows[None](None, f, None)[0], recombination.paper_predict(_Spans(0.3), f, CFG)[0])
    assert not np.allclose(rows[None](None, f, None), rows[CFG.hop](None, f, None))  # the paper's by default, not ours


def test_an_utterance_s_largest_jump_is_found_at_a_seam_or_not():
    track = np.zeros((300, 3))
    track[128:, 0] += 1.0  # a step at the seam where the third window begins (windows 0, 64, 128, 192, 236)
    track[100:, 1] += 1.0  # a step between two seams
    track[:, 2] = np.sin(np.arange(300) / 20.0) ** 3  # smooth, its largest bend wherever the curve puts it
    at, share = recombination.seam_peaks(track, CFG)
    bend = int(np.abs(np.diff(track[:, 2], 2)).argmax()) + 1
    assert at.tolist() == [True, False, any(abs(bend - s) <= 5 for s in (64, 128, 192, 236))]
    assert share == pytest.approx(4 * (CFG.span_k + 2) / 298)  # four seams, k + 2 frames each, of the 298 with a delta 2
    assert recombination.seam_peaks(track, CFG, hop=CFG.hop)[1] > 5 * share  # windows 8 apart: seams most everywhere
    for n in (300, 451, 640):
        jumpy, _ = recombination.paper_predict(_Spans(0.3), _features(n), CFG)
        assert recombination.seam_peaks(jumpy, CFG)[0].all()  # windows that disagree jump where they meet
        smooth, _ = recombination.paper_predict(_Spans(0.0), _features(n), CFG)
        assert not recombination.seam_peaks(smooth, CFG)[0].any()  # negative control: windows that agree do not
    with pytest.raises(HeadposeError, match="at least 3 frames"):
        recombination.seam_peaks(track[:2], CFG)


def test_one_pass_over_the_whole_utterance_has_no_seams():
    f = _features(451)
    agree = recombination.whole_predict(_Spans(0.0), f, CFG)
    np.testing.assert_allclose(agree, recombination.paper_predict(_Spans(0.0), f, CFG)[0], atol=1e-6)  # same frames
    model = _Spans(0.3).train()
    whole = recombination.whole_predict(model, f, CFG)  # one window: a single wobble, nowhere to jump
    assert whole.shape == (451, 3) and model.training  # the model is left as it was given
    assert not recombination.seam_peaks(whole, CFG)[0].any() and recombination.seam_peaks(
        recombination.paper_predict(_Spans(0.3), f, CFG)[0], CFG)[0].all()
