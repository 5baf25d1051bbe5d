"""Training windows, span targets and the mean reconstruction of paper sections 4.1, 5 and 7 (Figure 5).

The BLSTM reads a window of n steps of audio features (29 <= n <= 129) and at every step t predicts a span
of k frames of head rotation (1 <= k <= 29), centred on the step: frames t - (k-1)//2 ... t + k//2. So a
frame receives up to k predictions from one window (more where windows overlap), and an utterance's
trajectory is their mean, with no smoothing afterwards ("Each resulting motion coefficient has 1 to k
values, of which we take the mean", section 7).

Which predictions count, the same rule in training (the mask) and in reconstruction: a prediction made at
step t for frame f counts only if step t is a real frame of the utterance and f lies inside the utterance.
A span may reach past the window's edge while staying inside the utterance; that target is real and counts.

Utterances shorter than n steps are not dropped: they get one window starting at their first frame, with
zero features (the normalised mean) after their end. The padded steps make no prediction that counts, so
such an utterance contributes exactly like a longer one, only with padding the backward direction reads.

Memory: `WindowSet` holds every training window at once, n * (40 * 4 + k * 13) bytes per window (float32
x and y, bool mask). With the default hop n/2 that is about 2 * F * (160 + 13 k) bytes for F training
frames: ~40 MB for the quick corpus (88k frames); ~0.6 GB (k = 9) to ~1.2 GB (k = 29) for the paper's
six hours (about 1.1M training frames, both speakers); a single-actor model needs about half.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np
import torch

from headpose_lib.core.errors import HeadposeError
from headpose_lib.corpus.load import Utterance

ROLES = ("speaker", "listener")


@dataclass(frozen=True)
class WindowConfig:
    """Window length n, span k and the stride between training windows."""

    n_steps: int = 64        # time steps per window, 29 <= n <= 129 (n / 59.94 s)
    span_k: int = 9          # frames predicted per step, 1 <= k <= 29
    hop: int | None = None   # stride between training windows; None means n_steps // 2

    def __post_init__(self):
        for name in ("n_steps", "span_k"):
            if not isinstance(getattr(self, name), int) or isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be an int, got {getattr(self, name)!r}")
        if not 29 <= self.n_steps <= 129:
            raise ValueError(f"n_steps must lie in 29..129 (paper section 4.1), got {self.n_steps}")
        if not 1 <= self.span_k <= 29:
            raise ValueError(f"span_k must lie in 1..29 (paper section 4.1), got {self.span_k}")
        if self.hop is not None:
            check_hop(self.hop, self.n_steps)

    @property
    def train_hop(self) -> int:
        """The stride between training windows, hop or n_steps // 2."""
        return self.n_steps // 2 if self.hop is None else self.hop

    def offsets(self) -> np.ndarray:
        """Frame offsets of the centred span, -(k-1)//2 ... k//2, int64 (k,)."""
        return np.arange(self.span_k, dtype=np.int64) - (self.span_k - 1) // 2


def check_hop(hop: int, n_steps: int) -> None:
    """Raise ValueError unless 1 <= hop <= n_steps (a larger hop would skip frames)."""
    if not isinstance(hop, int) or isinstance(hop, bool) or not 1 <= hop <= n_steps:
        raise ValueError(f"hop must be an int in 1..n_steps ({n_steps}) so every frame is covered, got {hop!r}")


def window_starts(n_frames: int, cfg: WindowConfig, hop: int | None = None) -> np.ndarray:
    """First frames of windows covering 0..n_frames-1, the last aligned to the end, int64 (n_windows,)."""
    hop = cfg.train_hop if hop is None else hop
    check_hop(hop, cfg.n_steps)
    if n_frames < 1:
        raise ValueError(f"n_frames must be at least 1, got {n_frames}")
    last = n_frames - cfg.n_steps
    if last <= 0:  # shorter than one window: a single padded window
        return np.zeros(1, np.int64)
    starts = np.arange(0, last + 1, hop, dtype=np.int64)
    return starts if starts[-1] == last else np.append(starts, last)


def span_frames(starts: np.ndarray, n_frames: int, cfg: WindowConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step frames (W, n), target frames (W, n, k) and which predictions count (W, n, k) bool."""
    steps = np.asarray(starts, np.int64)[:, None] + np.arange(cfg.n_steps)  # (W, n)
    targets = steps[:, :, None] + cfg.offsets()                              # (W, n, k)
    valid = (steps < n_frames)[:, :, None] & (targets >= 0) & (targets < n_frames)  # (W, n, k)
    return steps, targets, valid


def gather_windows(features: np.ndarray, starts: np.ndarray, cfg: WindowConfig) -> np.ndarray:
    """Feature windows (W, n, 40), zero after the end of an utterance shorter than n."""
    n_frames = len(features)
    if n_frames < cfg.n_steps:
        pad = np.zeros((cfg.n_steps - n_frames, features.shape[1]), np.float32)
        features = np.concatenate([features, pad])  # (n, 40)
    steps = np.asarray(starts, np.int64)[:, None] + np.arange(cfg.n_steps)  # (W, n)
    return np.ascontiguousarray(features[steps], dtype=np.float32)          # (W, n, 40)


@dataclass
class Sequences:
    """Whole utterances for one role: (features (T, 40), motion (T, 3), utt) float32 each."""

    role: str
    items: list[tuple[np.ndarray, np.ndarray, Utterance]]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray, Utterance]:
        return self.items[i]

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray, Utterance]]:
        return iter(self.items)

    @property
    def n_frames(self) -> int:
        """Total frames over all utterances."""
        return sum(len(m) for _, m, _ in self.items)


def load_sequences(store, prepared, utterances: Sequence[Utterance], role: str) -> Sequences:
    """The speaker's normalised features and the role's normalised head track of each utterance."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    items = []
    for u in utterances:
        motion = np.ascontiguousarray(prepared.track(u, role), dtype=np.float32)             # (T, 3)
        features = np.ascontiguousarray(store.utterance(u), dtype=np.float32)                # (T, 40)
        if len(features) != len(motion) or len(motion) != u.n_frames:
            raise HeadposeError(None, f"utterance {u.utt_id}: {len(features)} feature frames, "
                                      f"{len(motion)} motion frames, expected {u.n_frames}")
        items.append((features, motion, u))
    return Sequences(role, items)


@dataclass
class WindowSet:
    """Every training window of some Sequences, stacked once into contiguous tensors."""

    x: torch.Tensor          # (N, n, 40) float32 audio features
    y: torch.Tensor          # (N, n, k, 3) float32 span targets, 0 where masked
    mask: torch.Tensor       # (N, n, k) bool, False where the target is outside the utterance or the step is padding
    utt_index: torch.Tensor  # (N,) int64 index into the Sequences
    starts: torch.Tensor     # (N,) int64 first frame of each window within its utterance
    cfg: WindowConfig

    @classmethod
    def build(cls, seqs: Sequences, cfg: WindowConfig, hop: int | None = None) -> "WindowSet":
        """Cut every utterance into windows (stride hop, default cfg.train_hop) with centred span targets."""
        xs, ys, masks, idx, st = [], [], [], [], []
        for i, (features, motion, _) in enumerate(seqs):
            starts = window_starts(len(motion), cfg, hop)
            _, targets, valid = span_frames(starts, len(motion), cfg)  # (W, n, k) twice
            y = motion[np.clip(targets, 0, len(motion) - 1)]           # (W, n, k, 3)
            ys.append(np.where(valid[..., None], y, np.float32(0)))
            xs.append(gather_windows(features, starts, cfg))            # (W, n, 40)
            masks.append(valid)
            idx.append(np.full(len(starts), i, np.int64))
            st.append(starts)
        if not xs:
            raise ValueError("no utterances to cut into windows")
        return cls(torch.from_numpy(np.concatenate(xs)), torch.from_numpy(np.concatenate(ys).astype(np.float32)),
                   torch.from_numpy(np.concatenate(masks)), torch.from_numpy(np.concatenate(idx)),
                   torch.from_numpy(np.concatenate(st)), cfg)

    def __len__(self) -> int:
        return self.x.shape[0]

    @property
    def nbytes(self) -> int:
        """Memory held by x, y and mask."""
        return sum(t.element_size() * t.nelement() for t in (self.x, self.y, self.mask))

    def to(self, device) -> "WindowSet":
        """The same windows on another device (e.g. once onto the GPU before training)."""
        return WindowSet(*(t.to(device) for t in (self.x, self.y, self.mask, self.utt_index, self.starts)), self.cfg)

    def n_batches(self, batch_size: int, drop_last: bool = False) -> int:
        """How many batches `batches` yields."""
        return len(self) // batch_size if drop_last else -(-len(self) // batch_size)

    def batches(self, batch_size: int, shuffle: bool = True, generator: torch.Generator | None = None,
                drop_last: bool = False) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """(x (B, n, 40), y (B, n, k, 3), mask (B, n, k)) in a seeded random or the stored order."""
        n = len(self)
        order = torch.randperm(n, generator=generator).to(self.x.device) if shuffle else None
        stop = n - n % batch_size if drop_last else n
        for i in range(0, stop, batch_size):
            if order is None:  # slices are views: no copy at all
                yield self.x[i:i + batch_size], self.y[i:i + batch_size], self.mask[i:i + batch_size]
            else:
                j = order[i:i + batch_size]
                yield self.x[j], self.y[j], self.mask[j]


def masked_mse(pred: torch.Tensor, y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the valid targets only: pred, y (B, n, k, 3), mask (B, n, k)."""
    sq = torch.where(mask.unsqueeze(-1), (pred - y) ** 2, pred.new_zeros(()))  # (B, n, k, 3)
    return sq.sum() / (mask.sum() * pred.shape[-1]).clamp_min(1)


def span_loss(model, batch) -> torch.Tensor:
    """The BLSTM's training loss on a WindowSet batch (x, y, mask): MSE over the valid span targets."""
    x, y, mask = batch  # (B, n, 40), (B, n, k, 3), (B, n, k)
    return masked_mse(model(x), y, mask)


def reconstruct(span_pred, window_starts: np.ndarray, n_frames: int,
                cfg: WindowConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean (T, 3) of every prediction landing on each frame, its count (T,) and all of them (T, c_max, 3), NaN-padded."""
    pred = span_pred.detach().cpu().numpy() if torch.is_tensor(span_pred) else np.asarray(span_pred)  # (W, n, k, 3)
    if pred.shape[1:3] != (cfg.n_steps, cfg.span_k) or len(pred) != len(window_starts):
        raise ValueError(f"span predictions {pred.shape}, expected ({len(window_starts)}, {cfg.n_steps}, {cfg.span_k}, 3)")
    _, targets, valid = span_frames(window_starts, n_frames, cfg)  # (W, n, k) twice
    frame, values = targets[valid], pred[valid].astype(np.float64)  # (P,), (P, 3) in (window, step, offset) order
    count = np.bincount(frame, minlength=n_frames)  # (T,)
    total = np.stack([np.bincount(frame, values[:, a], minlength=n_frames) for a in range(values.shape[1])], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (total / count[:, None]).astype(np.float32)  # (T, 3), NaN where no prediction landed
    order = np.argsort(frame, kind="stable")  # group by frame, keeping window and step order
    rank = np.arange(len(order)) - (np.cumsum(count) - count)[frame[order]]
    every = np.full((n_frames, max(int(count.max(initial=0)), 1), values.shape[1]), np.nan, np.float32)
    every[frame[order], rank] = values[order]  # (T, c_max, 3)
    return mean, count, every


def predict_utterance(model, features: np.ndarray, cfg: WindowConfig, hop: int | None = None,
                      device="cpu", batch_size: int = 256, bar=None) -> tuple[np.ndarray, dict]:
    """Slide windows over one utterance's features (T, 40) and return the mean trajectory (T, 3) and the rest.

    bar, a progress bar, advances by about T frames in all, batch by batch.
    """
    starts = window_starts(len(features), cfg, hop)
    x = torch.from_numpy(gather_windows(np.asarray(features, np.float32), starts, cfg))  # (W, n, 40)
    was_training = getattr(model, "training", False)
    if hasattr(model, "eval"):
        model.eval()  # no dropout at prediction time
    try:
        with torch.no_grad():
            parts = []
            for i in range(0, len(x), batch_size):
                parts.append(model(x[i:i + batch_size].to(device)).cpu())
                if bar is not None:  # frames done so far, in proportion to the windows done
                    bar.update(len(features) * min(i + batch_size, len(x)) // len(x) - len(features) * i // len(x))
            out = torch.cat(parts)
    finally:
        if was_training:
            model.train()
    if tuple(out.shape[:3]) != (len(x), cfg.n_steps, cfg.span_k):
        raise ValueError(f"model returned {tuple(out.shape)}, expected ({len(x)}, {cfg.n_steps}, {cfg.span_k}, 3)")
    mean, count, every = reconstruct(out, starts, len(features), cfg)
    return mean, {"count": count, "predictions": every, "starts": starts, "span_pred": out.numpy()}
