"""The shared checkpoint cache: run names and loading any model from its checkpoint alone."""

import pytest
import torch

from headpose_lib.core.errors import HeadposeError
from headpose_lib.models import blstm, cvae, prior_motion
from headpose_lib.models.windows import WindowConfig
from headpose_lib.training import cache
from headpose_lib.training.checkpoint import save_checkpoint
from headpose_lib.training.protocol import TrainConfig


def test_run_key_is_stable_and_sensitive():
    w = WindowConfig(n_steps=32)
    assert cache.run_key("a", w, 1) == cache.run_key("a", WindowConfig(n_steps=32), 1)
    assert cache.run_key("a", w, 1) != cache.run_key("a", WindowConfig(n_steps=33), 1)
    assert cache.protocol_key(TrainConfig(device="cpu")) == cache.protocol_key(TrainConfig(device="cuda"))
    assert cache.protocol_key(TrainConfig(seed=1)) != cache.protocol_key(TrainConfig(seed=2))


@pytest.mark.parametrize("model", [blstm.BLSTM(blstm.BLSTMConfig(n_hidden=4, n_layers=1)),
                                   prior_motion.PriorMotionBLSTM(prior_motion.PriorMotionConfig(n_hidden=4)),
                                   cvae.CVAE(cvae.CVAEConfig(n_hidden=4, n_encoder_hidden=4))])
def test_load_model_rebuilds_every_family(model, tmp_path):
    save_checkpoint(tmp_path / "m.pt", model, model.model_config())
    loaded, ckpt = cache.load_model(tmp_path / "m.pt")
    assert type(loaded) is type(model) and not loaded.training
    for a, b in zip(model.state_dict().values(), loaded.state_dict().values()):
        assert torch.equal(a, b)


def test_load_model_refuses_another_model(tmp_path):
    save_checkpoint(tmp_path / "lin.pt", torch.nn.Linear(2, 2), {})
    with pytest.raises(HeadposeError, match="not one of the headpose models"):
        cache.load_model(tmp_path / "lin.pt")


def test_load_model_refuses_a_config_that_does_not_fit(tmp_path):
    m = blstm.BLSTM(blstm.BLSTMConfig(n_hidden=4, n_layers=1))
    save_checkpoint(tmp_path / "bad.pt", m, {**m.model_config(), "n_hidden": 5})
    with pytest.raises(HeadposeError, match="do not fit BLSTM"):
        cache.load_model(tmp_path / "bad.pt")


def test_unknown_setup_is_refused(tiny_corpus):
    with pytest.raises(HeadposeError, match="unknown setup"):
        cache.ensure_prior_motion(tiny_corpus, "speaker_C", WindowConfig(n_steps=32, span_k=1),
                                         prior_motion.PriorMotionConfig(), TrainConfig(max_epochs=1))
