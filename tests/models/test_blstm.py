"""The deep BLSTM: shapes, the span range, and that each step's span depends on audio on both sides."""

import pytest
import torch

from headpose_lib.models import registry
from headpose_lib.models.blstm import BLSTM, BLSTMConfig
from headpose_lib.training import cache


def test_output_shape_and_config_round_trip():
    model = BLSTM(BLSTMConfig(n_hidden=8, n_layers=2, span_k=5))
    y = model(torch.randn(3, 29, 40))
    assert y.shape == (3, 29, 5, 3)
    again = BLSTM(BLSTMConfig(**model.model_config()))
    assert again.config == model.config


@pytest.mark.parametrize("k", [0, 30])
def test_span_outside_the_papers_range_is_refused(k):
    with pytest.raises(ValueError, match="span_k"):
        BLSTMConfig(span_k=k)


def test_a_step_sees_the_future():
    torch.manual_seed(0)
    model = BLSTM(BLSTMConfig(n_hidden=8, n_layers=1, span_k=3))
    x = torch.randn(1, 40, 40)
    x2 = x.clone()
    x2[0, 14:] += 1.0  # change only the future of step 10
    with torch.no_grad():
        d = (model(x) - model(x2)).abs()[0, :, :, :].amax(dim=(1, 2))  # (40,)
    assert d[10] > 1e-4  # the backward direction carries the future back


def test_ensure_blstm_trains_once_and_caches(tiny_corpus, monkeypatch):
    from headpose_lib.models import windows
    from headpose_lib.training import protocol as training
    wcfg = windows.WindowConfig(n_steps=29, span_k=3)
    mcfg = BLSTMConfig(n_hidden=8, n_layers=1, span_k=3)
    tcfg = training.TrainConfig(max_epochs=2, patience=1)
    trained = []  # one entry per call of the training protocol
    monkeypatch.setattr(cache, "train", lambda *a, **k: trained.append(a[4]) or training.train(*a, **k))
    model, ckpt = cache.ensure_blstm(tiny_corpus, "speaker_A", wcfg, mcfg, tcfg, batch_size=16, progress=False)
    assert len(trained) == 1
    assert len(ckpt["history"]) == 2 and ckpt["extra"]["setup"] == "speaker_A"
    assert len(ckpt["extra"]["feature_norm"]["mean"]) == 40 and len(ckpt["extra"]["motion_norm"]["std_deg"]) == 3
    best = next((tiny_corpus / "derived" / "checkpoints" / "blstm").glob("speaker_A-*/best.pt"))
    stamp = best.stat().st_mtime_ns
    again, _ = cache.ensure_blstm(tiny_corpus, "speaker_A", wcfg, mcfg, tcfg, batch_size=16, progress=False)
    assert best.stat().st_mtime_ns == stamp and len(trained) == 1  # loaded, not trained again
    for a, b in zip(model.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)


def test_setups_select_the_right_tracks(tiny_corpus):
    from headpose_lib.corpus.load import load_corpus
    utts = load_corpus(tiny_corpus).utterances
    ids = {setup: [u.utt_id for u in registry.setup_utterances(utts, setup)] for setup in registry.SETUPS}
    by_speaker = {a: [u.utt_id for u in utts if u.speaker == a] for a in "AB"}  # from the utterances alone
    assert by_speaker["A"] and by_speaker["B"]  # both actors speak, so every setup below is non-empty
    assert ids["speaker_A"] == by_speaker["A"] and ids["speaker_B"] == by_speaker["B"]  # complete, in order
    assert ids["listener_B"] == by_speaker["A"] and ids["listener_A"] == by_speaker["B"]  # B listens while A speaks
    assert ids["speaker_AB"] == ids["listener_AB"] == [u.utt_id for u in utts]
