"""The deep BLSTM of paper section 4.1 (Figure 2): audio features in, a span of k frames of head rotation out.

At every time step t of a window of n steps the network predicts k frames of rotation, centred on t
(frames t - (k-1)//2 ... t + k//2): a bidirectional network sees the audio on both sides of t, so a
centred span uses that context evenly and keeps every prediction within k/2 frames of the step that made
it. Each frame then receives up to k predictions, and `windows.reconstruct` takes their mean (Figure 5).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class BLSTMConfig:
    """Size of the network; the window length n lives in `windows.WindowConfig`."""

    n_input: int = 40     # log filterbank bands
    n_hidden: int = 64    # units per direction and layer
    n_layers: int = 2     # stacked bidirectional layers
    span_k: int = 9       # frames predicted per step, 1 <= k <= 29
    n_output: int = 3     # nod x, yaw y, roll z
    dropout: float = 0.0  # between LSTM layers

    def __post_init__(self):
        if not 1 <= self.span_k <= 29:
            raise ValueError(f"span_k must lie in 1..29 (paper section 4.1), got {self.span_k}")


class BLSTM(nn.Module):
    """Stacked bidirectional LSTM with a linear read-out of k frames of rotation per step."""

    def __init__(self, config: BLSTMConfig = BLSTMConfig()):
        super().__init__()
        self.config = config
        c = config
        self.lstm = nn.LSTM(c.n_input, c.n_hidden, c.n_layers, batch_first=True, bidirectional=True,
                            dropout=c.dropout if c.n_layers > 1 else 0.0)
        self.head = nn.Linear(2 * c.n_hidden, c.span_k * c.n_output)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Span predictions (batch, n, k, 3) for features x (batch, n, 40)."""
        h, _ = self.lstm(x)  # (batch, n, 2 * n_hidden): forward and backward states side by side
        y = self.head(h)     # (batch, n, k * 3)
        return y.view(x.shape[0], x.shape[1], self.config.span_k, self.config.n_output)

    def model_config(self) -> dict:
        """The constructor arguments, for the checkpoint."""
        return asdict(self.config)


# Training setups of the paper (section 5 and Table 2): whose head, predicted from which speech.
SETUPS = {
    "speaker_A": ("speaker", ("A",)), "speaker_B": ("speaker", ("B",)),
    "listener_A": ("listener", ("A",)), "listener_B": ("listener", ("B",)),
    "speaker_AB": ("speaker", ("A", "B")), "listener_AB": ("listener", ("A", "B")),
}


def setup_utterances(utterances, setup: str):
    """The utterances whose speaker (or listener) track belongs to the setup's actors."""
    role, actors = SETUPS[setup]
    return [u for u in utterances if (u.speaker if role == "speaker" else u.listener) in actors]


def _run_key(*parts) -> str:
    """A short hash of everything that defines a training run, naming its checkpoint folder."""
    import hashlib
    import json
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:10]


def ensure_blstm(corpus, setup: str, window_cfg, model_cfg: BLSTMConfig, train_cfg, batch_size: int = 32,
                 progress: bool = True):
    """A trained BLSTM for a setup: loaded from its checkpoint folder, else trained there with the protocol."""
    from dataclasses import asdict as _asdict

    from .feature_store import ensure_features
    from .paths import checkpoints_dir
    from .prepare import ensure_prepared
    from .seeding import set_seed
    from .splits import ensure_splits
    from .training import load_checkpoint, train
    from .windows import WindowSet, load_sequences, masked_mse

    role, _ = SETUPS[setup]
    prepared, store, splits = ensure_prepared(corpus), ensure_features(corpus), ensure_splits(corpus)
    key = _run_key(setup, _asdict(window_cfg), _asdict(model_cfg), {k: v for k, v in _asdict(train_cfg).items()
                   if k not in ("device", "prune")}, batch_size, sorted(u.utt_id for u in splits.of("train")))
    folder = checkpoints_dir(corpus) / "blstm" / f"{setup}-{key}"
    set_seed(train_cfg.seed)  # the initial weights depend only on the configuration
    model = BLSTM(model_cfg)
    if (folder / "best.pt").is_file():
        ckpt = load_checkpoint(folder / "best.pt")
        model.load_state_dict(ckpt["state_dict"])
        return model.eval(), ckpt
    sets = {name: WindowSet.build(load_sequences(store, prepared, setup_utterances(splits.of(name), setup), role), window_cfg)
            for name in ("train", "val")}

    def loss_fn(m, batch):
        x, y, mask = batch
        return masked_mse(m(x), y, mask)  # MSE over the valid span targets

    extra = {"setup": setup, "role": role, "window": _asdict(window_cfg), "batch_size": batch_size,
             "feature_norm": {"mean": store.norm.mean.tolist(), "std": store.norm.std.tolist()},
             "motion_norm": {"mean_deg": prepared.mean.tolist(), "std_deg": prepared.std.tolist()}}
    train(model, loss_fn, lambda epoch: sets["train"].batches(batch_size, True, torch.Generator().manual_seed(
          train_cfg.seed * 100003 + epoch)), lambda: sets["val"].batches(256, False), folder, train_cfg,
          model.model_config(), extra=extra, progress=progress)
    return model.eval(), load_checkpoint(folder / "best.pt")
