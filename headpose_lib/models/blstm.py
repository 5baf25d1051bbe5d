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
