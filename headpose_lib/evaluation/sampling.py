"""How a generative model's samples compare with the generator's true alternatives (notebook 07, issue 14).

For a set of test utterances, given each one's samples (S, T, 3), the generator's K true alternatives
(K, T, 3) and the recorded track (T, 3), all normalised:
- `cells`: the Table 1 cells of the first sample of each utterance over those of the first alternative,
  by group (speaker_A ... listener_B), and how many lie within 25%; `replicates`: that count for sample j
  against alternative j, j = 0, 1, ..., so that one draw's luck shows (`replicate_cells`);
- `speed`: the mean angular speed in deg/s over the alternatives'; `above_2hz`: the share of power above
  2 Hz over the alternatives';
- `across`: the spread across samples (mean pairwise RMS distance) over the alternatives'; `within`: each
  sample's own spread over time (its mean removed) over the alternatives';
- `mean_mse`: the MSE of the mean of the samples against the recording (the model's prediction under MSE).
"""

from __future__ import annotations

import numpy as np

from headpose_lib.corpus import stats
from headpose_lib.evaluation import figures, metrics

WITHIN = 0.25  # a cell "within 25%" of the truth's: |ratio - 1| <= 0.25


def within_spread(tracks) -> float:
    """Mean over tracks and axes of the standard deviation over time, each track's own mean removed."""
    return float(np.mean([np.std(t - t.mean(0), axis=0).mean() for t in tracks]))


def speed(tracks, deg: np.ndarray) -> float:
    """Mean angular speed in deg/s of normalised tracks (T, 3), deg the degrees per normalised unit (3,)."""
    return float(np.mean([np.linalg.norm(metrics.velocity(t * deg), axis=1).mean() for t in tracks]))


def fast_share(tracks, deg: np.ndarray, hz: float = 2.0) -> float:
    """The share of power above hz, mean over the axes, of normalised tracks."""
    return float(figures.energy_above(*figures.power_spectrum([t * deg for t in tracks]), hz).mean())


def cell_ratios(samples: list[np.ndarray], alternatives: list[np.ndarray], groups: list[str], j: int = 0,
                jt: int | None = None) -> dict[str, np.ndarray]:
    """group -> (2 deltas, 3 axes) Table 1 cells of the samples j over those of the alternatives jt (default j)."""
    jt = j if jt is None else jt
    out = {}
    for g in dict.fromkeys(groups):
        mine = [s[j] for s, h in zip(samples, groups) if h == g]
        true = [a[jt] for a, h in zip(alternatives, groups) if h == g]
        a, b = stats.table1({g: mine})[g], stats.table1({g: true})[g]
        out[g] = np.array([a["delta1"], a["delta2"]], float) / np.array([b["delta1"], b["delta2"]], float)
    return out


def cells_within(ratios) -> int:
    """How many cells of ratios (any shape) lie within 25% of 1."""
    return int((np.abs(np.asarray(ratios, float) - 1) <= WITHIN).sum())


def replicate_cells(samples: list[np.ndarray], alternatives: list[np.ndarray], groups: list[str],
                    truth: bool = False) -> list[int]:
    """The cells within 25% for sample j against alternative j, for every j that both have.

    truth=True scores the alternatives against themselves instead, alternative j against alternative j + 1: how
    many cells one true draw of the generator reaches against another, the test's ceiling.
    """
    n = min(len(a) for a in alternatives) if truth else min(min(len(s) for s in samples), min(len(a) for a in alternatives))
    mine = alternatives if truth else samples
    return [cells_within(list(cell_ratios(mine, alternatives, groups, j, (j + 1) % n if truth else j).values()))
            for j in range(n)]


def sample_figures(samples: list[np.ndarray], alternatives: list[np.ndarray], recorded: list[np.ndarray],
                   groups: list[str], deg: np.ndarray) -> dict:
    """The figures of the module docstring for one model's samples of a set of test utterances."""
    first, true = [s[0] for s in samples], [a[0] for a in alternatives]
    r = np.stack(list(cell_ratios(samples, alternatives, groups).values()))  # (groups, 2, 3)
    frames = sum(len(t) for t in recorded)
    return {"cells_within": cells_within(r), "n_cells": int(r.size),
            "replicates": replicate_cells(samples, alternatives, groups),
            "delta1": float(r[:, 0].mean()), "delta2": float(r[:, 1].mean()),
            "speed": speed(first, deg) / speed(true, deg), "speed_deg_s": speed(first, deg),
            "above_2hz": fast_share(first, deg) / fast_share(true, deg),
            "across": float(np.mean([metrics.pairwise_distance(s) for s in samples])
                            / np.mean([metrics.pairwise_distance(a) for a in alternatives])),
            "within": within_spread(first) / within_spread(true),
            "mean_mse": float(sum(((s.mean(0) - t) ** 2).sum() for s, t in zip(samples, recorded)) / (3 * frames))}


def code_samplers(model, store, prepared, utterances, role: str, w, hop: int, n_samples: int, seed: int) -> dict:
    """Our sequence CVAE decoding three kinds of latents, name -> sample(u, i) -> (n_samples, T, 3) (notebook 07).

    `its own codes`: the encoder's codes of u's recording (the decoder's best, no prediction); `another
    utterance's codes`: those of the next utterance in the list, fitted to u's length (real codes, wrong speech);
    `AR(1) prior`: draws of the CVAE's own prior, seeded by seed + i.
    """
    import torch

    from headpose_lib.evaluation.scoring import fit_length
    from headpose_lib.models import sequence_cvae, speech_prior
    own = {u.utt_id: speech_prior.utterance_codes(model, store.utterance(u), prepared.track(u, role), w)[0]
           for u in utterances}  # (T, L) each
    other = {u.utt_id: torch.from_numpy(fit_length(own[v.utt_id].numpy(), u.n_frames))
             for u, v in zip(utterances, utterances[1:] + utterances[:1])}

    def decode(codes):
        return lambda u, i: sequence_cvae.sample_utterance(model, store.utterance(u), w, z=codes[u.utt_id].expand(
            n_samples, -1, -1), hop=hop)[0]
    return {"its own codes": decode(own), "another utterance's codes": decode(other),
            "AR(1) prior": lambda u, i: sequence_cvae.sample_utterance(model, store.utterance(u), w, n_samples, seed + i,
                                                                      hop=hop)[0]}
