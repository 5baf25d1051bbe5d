"""The conditional variational autoencoder of paper section 4.3 (Figure 4): many plausible motions for one utterance.

Encoder Q(z | x): a BLSTM reads a window of head motion x (n frames, 3 angles); from its final forward and
backward states two separate linear layers give the mean and the log variance of a Gaussian over a latent
z with 3 dimensions (section 7.3). The encoder sees no audio: as in the paper, "we condition only the
decoder". Decoder P(x | z, c): a BLSTM reads the audio features c with z repeated at every step, and
predicts a span of k frames per step exactly as the BLSTM of section 4.1 does, so the same windows, mask
and mean reconstruction (`windows.py`) apply.

Objective (section 5: "the sum of the reconstruction loss and the Kullback-Leibler divergence"), per window:
    reconstruction = sum over valid targets of (prediction - target)^2 / k   (each frame is predicted k times)
    KL(Q(z | x) || N(0, I)) = 1/2 sum_j (mu_j^2 + sigma_j^2 - 1 - log sigma_j^2)
    loss = mean over windows of reconstruction + beta * KL          (beta = 1 is the paper's plain sum)
The reconstruction is a sum over the window rather than a mean, so that it and the KL keep the relative
weight of a Gaussian likelihood; a mean per element would let the KL term win and collapse the latent.

At prediction time z is drawn from the unit Gaussian, one z per utterance shared by all its windows, and the
decoder's spans are reconstructed as for the BLSTM (Figure 8).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from headpose_lib.models.windows import WindowConfig, predict_utterance

SETUPS = ("speaker_AB", "listener_AB")  # Table 4: one speaker and one listener model, both actors


@dataclass(frozen=True)
class CVAEConfig:
    """Size of the network of Figure 4."""

    n_input: int = 40           # log filterbank bands (the condition c)
    n_output: int = 3           # nod x, yaw y, roll z
    n_latent: int = 3           # dimensions of z (section 7.3)
    n_hidden: int = 32          # decoder BLSTM units per direction and layer
    n_layers: int = 2           # stacked decoder layers
    n_encoder_hidden: int = 32  # encoder BLSTM units per direction
    span_k: int = 9             # frames predicted per step, as for the BLSTM
    dropout: float = 0.0        # between decoder layers


class CVAE(nn.Module):
    """BLSTM encoder Q(z|x) with separate mean and log-variance heads; BLSTM decoder P(x|z, c)."""

    def __init__(self, config: CVAEConfig = CVAEConfig()):
        super().__init__()
        self.config = c = config
        self.encoder = nn.LSTM(c.n_output, c.n_encoder_hidden, 1, batch_first=True, bidirectional=True)
        self.mu = nn.Linear(2 * c.n_encoder_hidden, c.n_latent)      # the mean head ...
        self.logvar = nn.Linear(2 * c.n_encoder_hidden, c.n_latent)  # ... and its own log-variance head
        self.decoder = nn.LSTM(c.n_input + c.n_latent, c.n_hidden, c.n_layers, batch_first=True,
                               bidirectional=True, dropout=c.dropout if c.n_layers > 1 else 0.0)
        self.head = nn.Linear(2 * c.n_hidden, c.span_k * c.n_output)

    def encode(self, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log variance (batch, n_latent) each, of Q(z | motion (batch, n, 3))."""
        _, (h, _) = self.encoder(motion)     # h: (2, batch, n_encoder_hidden)
        state = torch.cat([h[-2], h[-1]], -1)  # (batch, 2 * n_encoder_hidden)
        return self.mu(state), self.logvar(state)

    def decode(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Span predictions (batch, n, k, 3) for features x (batch, n, 40) and latent z (batch, n_latent)."""
        zz = z[:, None].expand(-1, x.shape[1], -1)          # (batch, n, n_latent): z at every step
        h, _ = self.decoder(torch.cat([x, zz], -1))         # (batch, n, 2 * n_hidden)
        return self.head(h).view(x.shape[0], x.shape[1], self.config.span_k, self.config.n_output)

    def forward(self, x: torch.Tensor, motion: torch.Tensor):
        """(spans (batch, n, k, 3), mu, logvar) with z = mu + sigma * eps, the reparameterisation trick."""
        mu, logvar = self.encode(motion)
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)  # z ~ Q(z | x), differentiable in mu, logvar
        return self.decode(x, z), mu, logvar

    def model_config(self) -> dict:
        """The constructor arguments, for the checkpoint."""
        return asdict(self.config)


def kl_per_dim(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, sigma^2) || N(0, 1)) per window and latent dimension (batch, n_latent)."""
    return 0.5 * (mu ** 2 + logvar.exp() - 1.0 - logvar)


def centre_motion(y: torch.Tensor, mask: torch.Tensor, span_k: int) -> torch.Tensor:
    """The window's own motion (batch, n, 3) from span targets y (batch, n, k, 3): offset 0, zero where masked."""
    c = (span_k - 1) // 2  # the span index of offset 0
    return y[:, :, c] * mask[:, :, c, None]


def make_loss(beta: float = 1.0):
    """The CVAE objective: reconstruction + beta * KL, with the MSE and the KL per dimension reported."""
    def loss(model, batch):
        x, y, mask = batch
        pred, mu, logvar = model(x, centre_motion(y, mask, model.config.span_k))
        sq = torch.where(mask[..., None], (pred - y) ** 2, pred.new_zeros(()))  # (B, n, k, 3)
        recon = sq.sum((1, 2, 3)) / model.config.span_k                         # (B,)
        kl = kl_per_dim(mu, logvar)                                             # (B, n_latent)
        mse = sq.sum() / (mask.sum() * pred.shape[-1]).clamp_min(1)
        return {"loss": (recon + beta * kl.sum(1)).mean(), "mse": mse, "kl": kl.mean(0)}
    return loss


class _Decoder(nn.Module):
    """The decoder with a fixed z, as a model of features alone for `windows.predict_utterance`."""

    def __init__(self, cvae: CVAE, z: torch.Tensor):
        super().__init__()
        self.cvae, self.z = cvae, z  # z: (n_latent,)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cvae.decode(x, self.z.expand(x.shape[0], -1))  # (batch, n, k, 3)


def draw_z(n_samples: int, n_latent: int, seed: int) -> torch.Tensor:
    """n_samples latent vectors (n_samples, n_latent) from the unit Gaussian, reproducible from the seed."""
    return torch.randn(n_samples, n_latent, generator=torch.Generator().manual_seed(seed))


def sample_utterance(model: CVAE, features: np.ndarray, cfg: WindowConfig, n_samples: int = 1, seed: int = 0,
                     z: torch.Tensor | None = None, hop: int | None = None, bar=None) -> tuple[np.ndarray, torch.Tensor]:
    """Trajectories (S, T, 3) of one utterance's features (T, 40), one z per sample for all its windows."""
    z = draw_z(n_samples, model.config.n_latent, seed) if z is None else torch.as_tensor(z, dtype=torch.float32)
    model.eval()
    out = [predict_utterance(_Decoder(model, zi), features, cfg, hop, bar=bar)[0] for zi in z]  # S x (T, 3)
    return np.stack(out), z


def latent_effect(model: CVAE, features: np.ndarray, cfg: WindowConfig, values=(-2.0, 0.0, 2.0)) -> np.ndarray:
    """Trajectories (n_latent, len(values), T, 3): one latent dimension moved through values, the others 0."""
    L = model.config.n_latent
    out = []
    for d in range(L):
        z = torch.zeros(len(values), L)
        z[:, d] = torch.tensor(values, dtype=torch.float32)
        out.append(sample_utterance(model, features, cfg, z=z)[0])
    return np.stack(out)
