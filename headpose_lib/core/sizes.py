"""The CI sizes: the model sizes and protocol that the notebooks, `headpose train` and the benches default to.

Small enough that every notebook trains its models in minutes on two CPU cores; the paper-scale sizes are
in configs/paper.yaml and `experiment.paper_run.PaperConfig`. The notebooks' `parameters` cells read these
(`N_STEPS: int = CI.n_steps`), so a model one notebook trains is found in the checkpoint cache by the next.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CISizes:
    """Window, model sizes and protocol at CI size; the comments give the paper's value where it fixes one."""

    n_steps: int = 64            # window length n in frames, 29 <= n <= 129 (paper: 129)
    span_k: int = 9              # frames predicted per step, 1 <= k <= 29 (paper: 9)
    train_hop: int = 16          # stride between training windows (each frame in n_steps / hop = 4 of them)
    sequence_hop: int = 8        # our sequence CVAE's stride (notebooks 08-09): twice the windows, as it learns slower
    causal_hop: int = 32         # the causal models' stride (notebook 10; each frame in n_steps / hop = 2 windows)
    n_hidden: int = 32           # LSTM units per direction and layer
    n_layers: int = 2            # stacked LSTM layers
    n_motion_hidden: int = 16    # prior-motion BLSTM units per direction (notebook 06)
    n_prior: int = 45            # frames of prior motion (paper: 45)
    n_latent: int = 3            # CVAE latent dimensions (paper: 3)
    n_encoder_hidden: int = 32   # CVAE encoder units per direction
    beta: float = 1.0            # weight of the KL term (the paper's plain sum)
    segment: int = 4             # frames per latent of our sequence CVAE (notebook 09)
    lookahead: int = 6           # frames a causal model reads past each head frame (notebook 10, `headpose live`)
    batch_size: int = 32         # windows per batch
    max_epochs: int = 8          # cap on epochs per model (paper: none, the protocol to its end)
    patience: int = 2            # epochs without improvement before the lr drops (paper: 5)
    seed: int = 0                # seeds the initialisation and the shuffling
    n_alternatives: int = 8      # true alternatives per test utterance (synthetic corpus only)

    def hop_for(self, family: str) -> int:
        """The stride between a family's training windows (`headpose train`'s default, as the notebooks train it)."""
        return {"sequence_cvae": self.sequence_hop, "speech_prior": self.sequence_hop,
                "causal": self.causal_hop}.get(family, self.train_hop)


CI = CISizes()
