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


def ensure_blstm(corpus, setup: str, window_cfg, model_cfg: BLSTMConfig, train_cfg, batch_size: int = 32,
                 progress: bool = True):
    """A trained BLSTM for a setup: loaded from its checkpoint folder, else trained there with the protocol."""
    from .trained import ensure_trained
    from .windows import WindowSet, load_sequences, masked_mse

    def make_set(prepared, store, utterances, role):
        return WindowSet.build(load_sequences(store, prepared, utterances, role), window_cfg)

    def loss_fn(m, batch):
        x, y, mask = batch
        return masked_mse(m(x), y, mask)  # MSE over the valid span targets

    return ensure_trained(corpus, "blstm", setup, lambda: BLSTM(model_cfg), make_set, loss_fn,
                          (asdict(window_cfg), asdict(model_cfg)), train_cfg, batch_size,
                          extra={"window": asdict(window_cfg)}, progress=progress)
