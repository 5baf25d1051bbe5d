"""Trained models, made once per configuration and reused: the checkpoint cache the notebooks and the CLI share.

A training run is named by a short hash of everything that defines it: the model family and setup, the
window and model configurations, the protocol (`training.TrainConfig`, less the device), the batch size and
the ids of the training utterances. Its checkpoints live in `derived/checkpoints/<family>/<setup>-<hash>/`,
with `best.pt` the selected model. Asking again for the same run loads `best.pt`; an interrupted run resumes
from its last epoch (`training.train`). Every checkpoint carries what prediction needs without the corpus:
the role, the window configuration and the feature and motion normalisation (`extra`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Callable

import torch
from torch import nn

from .checkpoint import load_checkpoint, restore
from .errors import HeadposeError

# model class of a checkpoint -> (module, class, config class); imported lazily so the models can import us
FAMILIES = {
    "blstm": ("headpose_lib.blstm", "BLSTM", "BLSTMConfig"),
    "prior_motion": ("headpose_lib.prior_motion", "PriorMotionBLSTM", "PriorMotionConfig"),
    "cvae": ("headpose_lib.cvae", "CVAE", "CVAEConfig"),
}


def run_key(*parts) -> str:
    """A short hash of everything that defines a training run, naming its checkpoint folder."""
    plain = [asdict(p) if is_dataclass(p) else p for p in parts]
    return hashlib.sha256(json.dumps(plain, sort_keys=True, default=str).encode()).hexdigest()[:10]


def protocol_key(train_cfg) -> dict:
    """The TrainConfig fields that change the result (not the device, not the pruning of old epochs)."""
    return {k: v for k, v in asdict(train_cfg).items() if k not in ("device", "prune")}


def ensure_trained(corpus, family: str, setup: str, make_model: Callable[[], nn.Module], make_set: Callable,
                   loss_fn: Callable, key_parts: tuple, train_cfg, batch_size: int, extra: dict | None = None,
                   progress: bool = True):
    """A trained model of one family and setup: loaded from its run folder, else trained there first.

    make_set(prepared, store, utterances, role) returns an object whose batches(batch_size, shuffle, generator)
    yields what loss_fn(model, batch) reads; key_parts are the configurations that define the run.
    """
    from .blstm import SETUPS, setup_utterances
    from .feature_store import ensure_features
    from .paths import checkpoints_dir
    from .prepare import ensure_prepared
    from .seeding import set_seed
    from .splits import ensure_splits
    from .training import train

    if setup not in SETUPS:
        raise HeadposeError(None, f"unknown setup {setup!r}: choose from {sorted(SETUPS)}")
    role, _ = SETUPS[setup]
    prepared, store, splits = ensure_prepared(corpus), ensure_features(corpus), ensure_splits(corpus)
    key = run_key(setup, *key_parts, protocol_key(train_cfg), batch_size, sorted(u.utt_id for u in splits.of("train")))
    folder = checkpoints_dir(corpus) / family / f"{setup}-{key}"
    set_seed(train_cfg.seed)  # the initial weights depend only on the configuration
    model = make_model()
    if not (folder / "best.pt").is_file():
        sets = {name: make_set(prepared, store, setup_utterances(splits.of(name), setup), role)
                for name in ("train", "val")}
        info = {"family": family, "setup": setup, "role": role, "batch_size": batch_size,
                "feature_norm": {"mean": store.norm.mean.tolist(), "std": store.norm.std.tolist()},
                "motion_norm": {"mean_deg": prepared.mean.tolist(), "std_deg": prepared.std.tolist()},
                **(extra or {})}
        seed = train_cfg.seed
        train(model, loss_fn, lambda epoch: sets["train"].batches(batch_size, True, torch.Generator().manual_seed(
              seed * 100003 + epoch)), lambda: sets["val"].batches(256, False), folder, train_cfg,
              model.model_config(), extra=info, progress=progress)
    ckpt = restore(model, folder / "best.pt")
    return model.eval(), ckpt


def load_model(path) -> tuple[nn.Module, dict]:
    """Any headpose model from its checkpoint (weights_only), in eval mode, with the checkpoint."""
    import importlib
    path = Path(path)
    ckpt = load_checkpoint(path)
    by_class = {f"{m}.{c}": (m, c, cfg) for m, c, cfg in FAMILIES.values()}
    if ckpt["model_class"] not in by_class:
        raise HeadposeError(path, f"holds a {ckpt['model_class']}, not one of the headpose models "
                                  f"{sorted(by_class)}")
    module, cls, cfg = by_class[ckpt["model_class"]]
    mod = importlib.import_module(module)
    try:
        model = getattr(mod, cls)(getattr(mod, cfg)(**ckpt["model_config"]))
        model.load_state_dict(ckpt["state_dict"])
    except (TypeError, ValueError, RuntimeError) as e:
        raise HeadposeError(path, f"model configuration or weights do not fit {cls}: "
                                  f"{str(e).splitlines()[0]}") from None
    return model.eval(), ckpt
