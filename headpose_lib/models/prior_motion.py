"""The BLSTM with prior-motion conditioning of paper section 4.2 (Figure 3), and its recursive rollout.

Two inputs: a window of n steps of audio features and the P frames of head motion just before the window
(the "prior motion", P = 45 in section 7.2). A BLSTM reads the prior motion; its final forward and backward
states summarise the head's dynamic state at the start of the window and are repeated to the window's n
steps ("emitting from the final state of our motion input BLSTM, and repeating to match the output
duration"). Concatenated with the audio BLSTM's features, they feed a further BLSTM and a linear read-out of
one frame of rotation per step.

Prediction (Figure 3, "the output is recursively applied to the motion input"): seed with P frames of
existing motion, predict a window, commit its first `hop` frames, and take the last P frames of everything
committed so far (the seed, then the model's own output) as the next window's prior motion.

Training windows take their prior from the true track of the same actor in the session, frames
start - P ... start - 1, edge-padded before the session's first frame. A window whose prior touches a
frame the training set must not see (a removed reconstruction, or an utterance of another split) is
skipped, so no held-out motion enters training even as an input.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Iterator, Sequence

import numpy as np
import torch
from torch import nn

from headpose_lib.corpus.load import Utterance
from headpose_lib.models.windows import WindowConfig, gather_windows, masked_mse, window_starts

N_PRIOR = 45  # frames of prior motion (section 7.2)
SETUPS = ("speaker_A", "speaker_B", "listener_AB")  # Table 3: single-actor speakers, one listener model


@dataclass(frozen=True)
class PriorMotionConfig:
    """Size of the network of Figure 3."""

    n_input: int = 40          # log filterbank bands
    n_output: int = 3          # nod x, yaw y, roll z
    n_hidden: int = 32         # audio and output BLSTM units per direction
    n_layers: int = 2          # stacked layers of the audio BLSTM
    n_motion_hidden: int = 16  # prior-motion BLSTM units per direction
    n_prior: int = N_PRIOR     # frames of prior motion
    dropout: float = 0.0       # between the audio BLSTM's layers


class PriorMotionBLSTM(nn.Module):
    """Audio BLSTM + prior-motion BLSTM (final state repeated) -> BLSTM -> one frame of rotation per step."""

    def __init__(self, config: PriorMotionConfig = PriorMotionConfig()):
        super().__init__()
        self.config = c = config
        self.audio = nn.LSTM(c.n_input, c.n_hidden, c.n_layers, batch_first=True, bidirectional=True,
                             dropout=c.dropout if c.n_layers > 1 else 0.0)
        self.motion = nn.LSTM(c.n_output, c.n_motion_hidden, 1, batch_first=True, bidirectional=True)
        self.post = nn.LSTM(2 * c.n_hidden + 2 * c.n_motion_hidden, c.n_hidden, 1, batch_first=True,
                            bidirectional=True)
        self.head = nn.Linear(2 * c.n_hidden, c.n_output)

    def forward(self, x: torch.Tensor, prior: torch.Tensor) -> torch.Tensor:
        """Rotation (batch, n, 3) for features x (batch, n, 40) and prior motion (batch, P, 3)."""
        a, _ = self.audio(x)                        # (batch, n, 2 * n_hidden)
        _, (h, _) = self.motion(prior)              # h: (2, batch, n_motion_hidden), forward and backward
        state = torch.cat([h[-2], h[-1]], dim=-1)   # (batch, 2 * n_motion_hidden): the final states
        state = state[:, None].expand(-1, x.shape[1], -1)  # (batch, n, 2 * n_motion_hidden): repeated to n
        p, _ = self.post(torch.cat([a, state], -1))  # (batch, n, 2 * n_hidden)
        return self.head(p)                         # (batch, n, 3)

    def model_config(self) -> dict:
        """The constructor arguments, for the checkpoint."""
        return asdict(self.config)


def blocked_frames(prepared, utterances: Sequence[Utterance]) -> dict[tuple[str, str], np.ndarray]:
    """(session, actor) -> bool (n_frames,): frames inside the given utterances, both heads."""
    out: dict[tuple[str, str], np.ndarray] = {}
    for u in utterances:
        for actor in (u.speaker, u.listener):
            key = (u.session, actor)
            if not prepared.has_track(u.session, actor):  # an untracked partner has no frames to block
                continue
            if key not in out:
                out[key] = np.zeros(len(prepared.pose(u.session, actor)), bool)
            out[key][u.start_frame:u.end_frame] = True
    return out


def with_invalid(prepared, blocked: dict[tuple[str, str], np.ndarray]) -> dict[tuple[str, str], np.ndarray]:
    """The blocked frames plus every invalid tracking frame (valid_<actor>.npy), inside utterances or between them."""
    for (session, actor), valid in prepared.valid_masks().items():
        if not valid.all():
            blocked[(session, actor)] = blocked.get((session, actor), np.zeros(len(valid), bool)) | ~valid
    return blocked


def removed_frames(prepared) -> dict[tuple[str, str], np.ndarray]:
    """Frames no seed may come from: the utterances that preparation removed (both heads) and invalid tracking."""
    kept = {u.utt_id for u in prepared.utterances()}
    return with_invalid(prepared, blocked_frames(prepared, [u for u in prepared.utterances(kept=False)
                                                            if u.utt_id not in kept]))


def held_out_frames(prepared, split, name: str) -> dict[tuple[str, str], np.ndarray]:
    """Frames a set of split `name` must not see: every utterance outside that split, removed ones included."""
    inside = {u.utt_id for u in split.of(name)}
    return with_invalid(prepared, blocked_frames(prepared, [u for u in prepared.utterances(kept=False)
                                                            if u.utt_id not in inside]))


def prior_frames(track: np.ndarray, start: int, n_prior: int) -> np.ndarray:
    """Frames start - n_prior ... start - 1 of a session track (T, 3), edge-padded before frame 0."""
    idx = np.clip(np.arange(start - n_prior, start), 0, len(track) - 1)
    return np.asarray(track[idx], np.float32)  # (n_prior, 3)


def seed_motion(prepared, utt: Utterance, role: str, n_prior: int = N_PRIOR,
                blocked: dict | None = None) -> np.ndarray | None:
    """The n_prior normalised frames before an utterance of the role's head, None if a blocked frame is among them."""
    actor = utt.speaker if role == "speaker" else utt.listener
    if blocked is not None and (utt.session, actor) in blocked:
        lo = max(utt.start_frame - n_prior, 0)
        if blocked[(utt.session, actor)][lo:utt.start_frame].any():
            return None
    return prior_frames(prepared.pose(utt.session, actor), utt.start_frame, n_prior)


def rest_seed(mean_deg, std_deg, n_prior: int = N_PRIOR) -> np.ndarray:
    """A head at rest (0 degrees on every axis) for n_prior frames, normalised by mean and std (n_prior, 3)."""
    return np.tile(((0.0 - np.asarray(mean_deg)) / np.asarray(std_deg)).astype(np.float32), (n_prior, 1))


def start_motion(prepared, utt: Utterance, role: str, n_prior: int = N_PRIOR, blocked: dict | None = None) -> np.ndarray:
    """The seed of an utterance's rollout: the motion before it, or a head at rest where that is blocked."""
    seed = seed_motion(prepared, utt, role, n_prior, blocked)
    return rest_seed(prepared.mean, prepared.std, n_prior) if seed is None else seed


@dataclass
class PriorWindowSet:
    """Training windows with their prior motion, stacked once."""

    x: torch.Tensor      # (N, n, 40) audio features
    prior: torch.Tensor  # (N, P, 3) true motion before each window
    y: torch.Tensor      # (N, n, 3) targets, 0 on padding
    mask: torch.Tensor   # (N, n) bool, False on steps after the end of a short utterance
    skipped: int         # windows left out because their prior touched a blocked frame

    @classmethod
    def build(cls, prepared, store, utterances: Sequence[Utterance], role: str, cfg: WindowConfig,
              n_prior: int = N_PRIOR, blocked: dict | None = None) -> "PriorWindowSet":
        """Windows (stride cfg.train_hop) of every utterance's features, prior motion and target track."""
        xs, ps, ys, ms, skipped = [], [], [], [], 0
        for u in utterances:
            actor = u.speaker if role == "speaker" else u.listener
            track = prepared.pose(u.session, actor)  # (session frames, 3) normalised
            feats = np.asarray(store.utterance(u), np.float32)  # (T, 40)
            starts = window_starts(u.n_frames, cfg)
            bad = blocked.get((u.session, actor)) if blocked else None
            keep = [s for s in starts if bad is None or not bad[max(u.start_frame + s - n_prior, 0):u.start_frame + s].any()]
            skipped += len(starts) - len(keep)
            if not keep:
                continue
            keep = np.asarray(keep, np.int64)
            xs.append(gather_windows(feats, keep, cfg))  # (W, n, 40)
            ps.append(np.stack([prior_frames(track, u.start_frame + s, n_prior) for s in keep]))  # (W, P, 3)
            steps = keep[:, None] + np.arange(cfg.n_steps)  # (W, n) frames within the utterance
            valid = steps < u.n_frames
            y = track[u.start_frame + np.minimum(steps, u.n_frames - 1)]  # (W, n, 3)
            ys.append(np.where(valid[..., None], y, 0).astype(np.float32))
            ms.append(valid)
        if not xs:
            raise ValueError("no training windows: every window's prior motion touched a blocked frame")
        t = [torch.from_numpy(np.concatenate(a)) for a in (xs, ps, ys, ms)]
        return cls(*t, skipped)

    def __len__(self) -> int:
        return self.x.shape[0]

    def batches(self, batch_size: int, shuffle: bool = True,
                generator: torch.Generator | None = None) -> Iterator[tuple[torch.Tensor, ...]]:
        """(x (B, n, 40), prior (B, P, 3), y (B, n, 3), mask (B, n)) in a seeded random or the stored order."""
        order = torch.randperm(len(self), generator=generator) if shuffle else torch.arange(len(self))
        for i in range(0, len(self), batch_size):
            j = order[i:i + batch_size]
            yield self.x[j], self.prior[j], self.y[j], self.mask[j]


def loss(model, batch) -> torch.Tensor:
    """MSE over the valid steps of a batch (section 5's objective)."""
    x, prior, y, mask = batch
    return masked_mse(model(x, prior)[:, :, None], y[:, :, None], mask[:, :, None])


def rollout(model, features: np.ndarray, seed: np.ndarray, n_steps: int, hop: int | None = None,
            true_motion: np.ndarray | None = None, crossfade: bool = True, bar=None) -> tuple[np.ndarray, dict]:
    """Predict a whole utterance (T, 3) from its features (T, 40), feeding the output back as prior motion.

    Each window commits `hop` frames (default n_steps // 2); the last window is aligned to the end and
    commits the rest. The prior of every window is the last P committed frames, the seed first. With
    true_motion (T, 3) the prior comes from the truth instead (teacher forcing, for comparison).

    A new window never continues the previous one exactly, so committing its frames as they are leaves a
    step at every seam, which dominates the delta statistics. With crossfade (our addition; the paper does
    not say how windows join) the frames the previous window also predicted are blended linearly from its
    prediction to the new one's over the overlap, and the blended frames are what is committed and fed back.
    """
    n_prior, T = len(seed), len(features)
    hop = n_steps // 2 if hop is None else hop
    if not 1 <= hop <= n_steps:
        raise ValueError(f"hop must lie in 1..{n_steps}, got {hop}")
    cfg = WindowConfig(n_steps=n_steps, span_k=1)
    features = np.asarray(features, np.float32)  # (T, 40)
    history = np.asarray(seed, np.float32)  # (P + committed, 3): the seed, then the committed frames
    source = None if true_motion is None else np.concatenate([history, np.asarray(true_motion, np.float32)])
    info = {"starts": [], "priors": []}
    last = None  # (start, output) of the previous window
    model.eval()
    with torch.no_grad():
        while len(history) - n_prior < T:
            done = len(history) - n_prior
            start = min(done, max(T - n_steps, 0))  # the last window is aligned to the end
            past = history if source is None else source
            prior = past[start:start + n_prior]  # (P, 3): the frames just before the window
            x = gather_windows(features, np.array([start]), cfg)  # (1, n, 40)
            out = model(torch.from_numpy(x), torch.from_numpy(prior)[None])[0].numpy()  # (n, 3)
            stop = T if start + n_steps >= T else done + hop
            new = out[done - start:stop - start].copy()  # (stop - done, 3) the frames this window commits
            if crossfade and last is not None:
                overlap = min(len(new), last[0] + n_steps - done)  # frames the previous window predicted too
                w = (np.arange(1, overlap + 1) / (overlap + 1))[:, None]  # (overlap, 1) rising to the new window
                new[:overlap] = (1 - w) * last[1][done - last[0]:done - last[0] + overlap] + w * new[:overlap]
            last = (start, out)
            history = np.concatenate([history, new.astype(np.float32)])
            if bar is not None:
                bar.update(len(new))
            info["starts"].append(start)
            info["priors"].append(prior)
    return history[n_prior:], info


def error_after_seed(preds: Sequence[np.ndarray], trues: Sequence[np.ndarray], horizons_s: Sequence[float],
                     fps: float) -> np.ndarray:
    """MSE (len(horizons), 3) over the first h seconds of every utterance (all of it for h = inf), pooled."""
    out = np.zeros((len(horizons_s), 3))
    for i, h in enumerate(horizons_s):
        n = None if np.isinf(h) else int(round(h * fps))
        sq = np.concatenate([(p[:n] - t[:n]) ** 2 for p, t in zip(preds, trues)])  # (frames, 3)
        out[i] = sq.mean(0)
    return out


def error_curve(preds: Sequence[np.ndarray], trues: Sequence[np.ndarray], bin_s: float, max_s: float,
                fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Bin centres (B,) in seconds after the seed and the MSE per bin (B,) over axes and utterances."""
    edges = np.arange(0.0, max_s + 1e-9, bin_s)
    sums, counts = np.zeros(len(edges) - 1), np.zeros(len(edges) - 1)
    for p, t in zip(preds, trues):
        b = np.digitize(np.arange(len(t)) / fps, edges) - 1  # (T,) bin of each frame
        ok = b < len(sums)
        sums += np.bincount(b[ok], ((p - t) ** 2).mean(1)[ok], len(sums))
        counts += np.bincount(b[ok], minlength=len(sums))
    with np.errstate(invalid="ignore"):
        return (edges[:-1] + edges[1:]) / 2, sums / counts
