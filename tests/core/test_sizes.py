"""The CI sizes: each family's training stride is the one its notebook trains with."""

from __future__ import annotations

from headpose_lib.core.sizes import CI
from headpose_lib.evaluation.lookahead import CurveSizes
from headpose_lib.evaluation.scoring import Sizes


def test_each_family_trains_at_its_notebooks_stride():
    nb = Sizes()  # notebooks 05-09
    assert [CI.hop_for(f) for f in ("blstm", "prior_motion", "cvae")] == [nb.train_hop] * 3
    assert CI.hop_for("sequence_cvae") == CI.hop_for("speech_prior") == nb.sequence_hop != nb.train_hop
    assert CI.hop_for("causal") == CurveSizes().causal_hop != nb.train_hop  # notebook 10
