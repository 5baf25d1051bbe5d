"""Trained models, made once per configuration and reused: the checkpoint cache the notebooks and the CLI share.

A training run is named by a short hash of everything that defines it: the model family and setup, the
window and model configurations, the protocol (`protocol.TrainConfig`, less the device), the batch size, the
ids of the training utterances and the motion and feature normalisations (which change with the data).
Its checkpoints live in `derived/checkpoints/<family>/<setup>-<hash>/`,
with `best.pt` the selected model. Asking again for the same run loads `best.pt`; an interrupted run resumes
from its last epoch (`protocol.train`). Every checkpoint carries what prediction needs without the corpus:
the role, the window configuration and the feature and motion normalisation (`extra`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import checkpoints_dir
from headpose_lib.core.seeding import set_seed
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.corpus.splits import NoData
from headpose_lib.features.store import ensure_features
from headpose_lib.models.blstm import BLSTM, BLSTMConfig
from headpose_lib.models.cvae import CVAE, CVAEConfig, make_loss
from headpose_lib.models.prior_motion import PriorMotionBLSTM, PriorMotionConfig, PriorWindowSet, held_out_frames, loss
from headpose_lib.models.registry import FAMILIES, SETUPS, family_of, setup_utterances
from headpose_lib.models.windows import WindowConfig, WindowSet, load_sequences, span_loss
from headpose_lib.training.checkpoint import load_checkpoint, restore
from headpose_lib.training.protocol import TrainConfig, train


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
    if setup not in SETUPS:
        raise HeadposeError(None, f"unknown setup {setup!r}: choose from {sorted(SETUPS)}")
    role, _ = SETUPS[setup]
    prepared, store, splits = ensure_prepared(corpus), ensure_features(corpus), ensure_splits(corpus)
    data = [np.round(np.concatenate([prepared.mean, prepared.std, store.norm.mean, store.norm.std]), 5).tolist()]
    key = run_key(setup, *key_parts, protocol_key(train_cfg), batch_size, sorted(u.utt_id for u in splits.of("train")),
                  data)  # the normalisations stand for the data: new poses or audio under the same ids retrain
    folder = checkpoints_dir(corpus) / family / f"{setup}-{key}"
    set_seed(train_cfg.seed)  # the initial weights depend only on the configuration
    model = make_model()
    if not (folder / "best.pt").is_file():
        utts = {name: setup_utterances(splits.of(name, role), setup) for name in ("train", "val")}  # the role's kept tracks
        for name, us in utts.items():
            if not us:  # say, the roles of an untracked partner
                raise NoData(corpus, f"setup {setup} has no {name} utterances on this corpus (no kept {role} track "
                                     f"of {' or '.join(SETUPS[setup][1])}): it cannot be trained")
        sets = {name: make_set(prepared, store, us, role) for name, us in utts.items()}
        info = {"family": family, "setup": setup, "role": role, "batch_size": batch_size,
                "feature_norm": {"mean": store.norm.mean.tolist(), "std": store.norm.std.tolist()},
                "motion_norm": {"mean_deg": prepared.mean.tolist(), "std_deg": prepared.std.tolist()},
                **(extra or {})}
        seed = train_cfg.seed
        train(model, loss_fn, lambda epoch: sets["train"].batches(batch_size, True, torch.Generator().manual_seed(
              seed * 100003 + epoch)), lambda: sets["val"].batches(256, False), folder, train_cfg,
              model.model_config(), extra=info, progress=progress)
    ckpt = restore(model, folder / "best.pt")
    ckpt["path"] = str(folder / "best.pt")  # where it lives, for the caller (not stored in the file)
    return model.eval(), ckpt


def ensure_blstm(corpus, setup: str, window_cfg, model_cfg: BLSTMConfig, train_cfg, batch_size: int = 32,
                 progress: bool = True):
    """A trained BLSTM for a setup: loaded from its checkpoint folder, else trained there with the protocol."""
    def make_set(prepared, store, utterances, role):
        return WindowSet.build(load_sequences(store, prepared, utterances, role), window_cfg)

    return ensure_trained(corpus, "blstm", setup, lambda: BLSTM(model_cfg), make_set, span_loss,
                          (asdict(window_cfg), asdict(model_cfg)), train_cfg, batch_size,
                          extra={"window": asdict(window_cfg)}, progress=progress)


def ensure_prior_motion(corpus, setup: str, window_cfg: WindowConfig, model_cfg: PriorMotionConfig, train_cfg,
                        batch_size: int = 32, progress: bool = True):
    """A trained prior-motion BLSTM for a setup, from its checkpoint folder or trained there first."""
    split = ensure_splits(corpus)

    def make_set(prepared, store, utterances, role):
        name = split[utterances[0].utt_id]  # which split this set is: every other one is held out of it
        return PriorWindowSet.build(prepared, store, utterances, role, window_cfg, model_cfg.n_prior,
                                    held_out_frames(prepared, split, name))

    return ensure_trained(corpus, "prior_motion", setup, lambda: PriorMotionBLSTM(model_cfg), make_set, loss,
                          (asdict(window_cfg), asdict(model_cfg)), train_cfg, batch_size,
                          extra={"window": asdict(window_cfg)}, progress=progress)


def ensure_cvae(corpus, setup: str, window_cfg: WindowConfig, model_cfg: CVAEConfig, train_cfg,
                batch_size: int = 32, beta: float = 1.0, progress: bool = True):
    """A trained CVAE for a setup, from its checkpoint folder or trained there first with the protocol."""
    if window_cfg.span_k != model_cfg.span_k:
        raise ValueError(f"window span_k {window_cfg.span_k} != model span_k {model_cfg.span_k}")

    def make_set(prepared, store, utterances, role):
        return WindowSet.build(load_sequences(store, prepared, utterances, role), window_cfg)

    return ensure_trained(corpus, "cvae", setup, lambda: CVAE(model_cfg), make_set, make_loss(beta),
                          (asdict(window_cfg), asdict(model_cfg), {"beta": beta}), train_cfg, batch_size,
                          extra={"window": asdict(window_cfg), "beta": beta}, progress=progress)


def train_family(corpus, family: str, setup: str, *, n_steps: int = 64, span_k: int = 9, hop: int = 8,
                 n_hidden: int = 32, n_layers: int = 2, max_epochs: int | None = None, patience: int = 5,
                 seed: int = 0, batch_size: int = 32, progress: bool = True) -> tuple[Path, dict]:
    """Train (or load) one model of a family with the protocol; the path of its best.pt and the checkpoint."""
    tcfg = TrainConfig(patience=patience, max_epochs=max_epochs, seed=seed)
    try:
        if family == "blstm":
            w = WindowConfig(n_steps=n_steps, span_k=span_k, hop=hop)
            _, ckpt = ensure_blstm(corpus, setup, w, BLSTMConfig(n_hidden=n_hidden, n_layers=n_layers, span_k=span_k),
                                   tcfg, batch_size, progress)
        elif family == "prior_motion":
            w = WindowConfig(n_steps=n_steps, span_k=1, hop=hop)
            _, ckpt = ensure_prior_motion(corpus, setup, w, PriorMotionConfig(n_hidden=n_hidden, n_layers=n_layers),
                                          tcfg, batch_size, progress)
        elif family == "cvae":
            w = WindowConfig(n_steps=n_steps, span_k=span_k, hop=hop)
            m = CVAEConfig(n_hidden=n_hidden, n_layers=n_layers, n_encoder_hidden=n_hidden, span_k=span_k)
            _, ckpt = ensure_cvae(corpus, setup, w, m, tcfg, batch_size, progress=progress)
        else:
            raise HeadposeError(None, f"unknown model family {family!r}: choose from {sorted(FAMILIES)}")
    except ValueError as e:  # a window or model size outside the paper's ranges
        raise HeadposeError(None, str(e)) from None
    return Path(ckpt["path"]), ckpt


def list_checkpoints(corpus) -> list[dict]:
    """Every trained model (best.pt) of a corpus: family, setup, role, epochs, validation loss and path."""
    rows = []
    for path in sorted(checkpoints_dir(corpus).glob("*/*/best.pt")):
        ckpt = load_checkpoint(path)
        extra = ckpt.get("extra") or {}
        rows.append({"family": path.parent.parent.name, "setup": extra.get("setup", "?"), "role": extra.get("role", "?"),
                     "epochs": len(ckpt["history"]), "val_loss": ckpt["val_loss"], "path": path})
    return rows


def load_model(path) -> tuple[nn.Module, dict]:
    """Any headpose model from its checkpoint (weights_only), in eval mode, with the checkpoint."""
    path = Path(path)
    ckpt = load_checkpoint(path)
    try:
        cls, cfg = FAMILIES[family_of(ckpt["model_class"])]
    except KeyError:
        raise HeadposeError(path, f"holds a {ckpt['model_class']}, not one of the headpose models "
                                  f"{sorted(c.__qualname__ for c, _ in FAMILIES.values())}") from None
    try:
        model = cls(cfg(**ckpt["model_config"]))
        model.load_state_dict(ckpt["state_dict"])
    except (TypeError, ValueError, RuntimeError) as e:
        raise HeadposeError(path, f"model configuration or weights do not fit {cls.__qualname__}: "
                                  f"{str(e).splitlines()[0]}") from None
    return model.eval(), ckpt
