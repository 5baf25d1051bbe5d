"""The speech prior in the checkpoint cache: fitted after its sequence CVAE, on the CVAE's windows, loaded the second time."""

from pathlib import Path

import torch

from headpose_lib.models.speech_prior import SpeechPriorCVAE
from headpose_lib.training import cache
from headpose_lib.training.protocol import TrainConfig
from headpose_lib.training.speech_prior import ensure_speech_prior, train_speech_prior


def test_fitted_after_its_cvae_on_its_codes_and_loaded_the_second_time(tiny_corpus):
    # `headpose train speech_prior`: the BLSTM, then the sequence CVAE on it, then the prior on the CVAE's codes
    path, ckpt = train_speech_prior(tiny_corpus, "speaker_AB", n_steps=32, span_k=5, hop=16, n_hidden=8, n_layers=1,
                                    max_epochs=2, patience=1, batch_size=64, progress=False)
    assert path.name == "best.pt" and path.parent.parent.name == "speech_prior" and ckpt["model_class"] == "SpeechPriorCVAE"
    assert len(ckpt["history"]) == 2 and ckpt["extra"]["setup"] == "speaker_AB" and ckpt["extra"]["window"]["n_steps"] == 32
    cvae_path = path.parent.parent.parent / "sequence_cvae" / ckpt["extra"]["cvae"] / "best.pt"
    cvae = cache.load_model(cvae_path)
    prior, _ = cache.load_model(path)  # one checkpoint that samples without the corpus
    assert isinstance(prior, SpeechPriorCVAE)
    for name, p in prior.cvae.state_dict().items():  # the CVAE inside is its sequence CVAE, untouched by the fit
        torch.testing.assert_close(p, cvae[0].state_dict()[name])
    stamp = path.stat().st_mtime_ns
    cvae[1]["path"] = str(cvae_path)
    again, ckpt2 = ensure_speech_prior(tiny_corpus, "speaker_AB", cvae, 8, TrainConfig(patience=1, max_epochs=2, seed=0),
                                       64, progress=False)
    assert Path(ckpt2["path"]) == path and path.stat().st_mtime_ns == stamp, "fitted a second time"
    for name, p in again.state_dict().items():
        torch.testing.assert_close(p, prior.state_dict()[name])
