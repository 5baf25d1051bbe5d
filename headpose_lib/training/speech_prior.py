"""Our CVAE's speech prior (notebook 07) in the checkpoint cache: fitted after the sequence CVAE, on its windows.

The second stage of `models/speech_prior.py`. Its run is named, as every run is, by a hash of what defines
it, here with the sequence CVAE's own run folder: a CVAE trained again gets its prior fitted again. The
checkpoint holds the frozen CVAE and the prior together, so that it samples without the corpus.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from headpose_lib.models.speech_prior import SpeechPriorCVAE, SpeechPriorConfig, loss
from headpose_lib.models.windows import WindowConfig, WindowSet, load_sequences
from headpose_lib.training.cache import ensure_trained


def ensure_speech_prior(corpus, setup: str, cvae, n_hidden: int, train_cfg, batch_size: int = 32,
                        progress: bool = True):
    """The speech prior of a trained sequence CVAE, cvae = (model, checkpoint): loaded from its run folder, else fitted there.

    It reads the CVAE's own training windows (the checkpoint's window configuration) and follows its protocol.
    """
    model, ckpt = cvae
    window_cfg = WindowConfig(**ckpt["extra"]["window"])
    config = SpeechPriorConfig(cvae=model.model_config(), n_hidden=n_hidden)

    def make_model():
        prior = SpeechPriorCVAE(config)
        prior.cvae.load_state_dict(model.state_dict())
        return prior

    def make_set(prepared, store, utterances, role):
        return WindowSet.build(load_sequences(store, prepared, utterances, role), window_cfg)

    key = {"cvae": Path(ckpt["path"]).parent.name}  # the CVAE's run: its codes are what the prior learns
    return ensure_trained(corpus, "speech_prior", setup, make_model, make_set, loss,
                          (asdict(window_cfg), asdict(config), key), train_cfg, batch_size,
                          extra={"window": asdict(window_cfg), **key, **{k: ckpt["extra"][k] for k in ("beta", "mean")
                                                                        if k in ckpt["extra"]}},
                          progress=progress)
