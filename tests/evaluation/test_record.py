"""Reading the paper-scale record: the budget claims, the look-ahead curve and the notebooks' summaries."""

import numpy as np

from headpose_lib.evaluation import record
from headpose_lib.training.fingerprint import CODE, code_fingerprint


def entry(family, train_s, wall_s, epochs=10):
    return {"family": family, "train_seconds": train_s, "wall_s": wall_s, "epochs": epochs}


def test_the_budget_counts_every_session_s_epochs_not_the_last_process():
    res = {"models": {"blstm/speaker_A": entry("blstm", 20 * 60, 20 * 60),
                      "cvae/listener_AB": entry("cvae", 60 * 60, 30 * 60),  # resumed: its last process ran 30 min
                      "speech_prior/speaker_AB": entry("speech_prior", 39 * 60, 39 * 60)}}
    paper_claims, ours = record.budget_claims(res)
    assert paper_claims[1] == "does not hold" and "over it: cvae/listener_AB 60.0 min;" in paper_claims[2]
    assert "2 models" in paper_claims[2] and ours[1] == "holds" and "the longest speech_prior/speaker_AB 39.0 min" in ours[2]
    res["models"]["cvae/listener_AB"]["train_seconds"] = 35 * 60
    assert record.budget_claims(res)[0][1] == "holds"


def scored(family, setup, mse, fp):
    t = {"mse": mse, "mse_ci": [mse * 0.9, mse * 1.1], "over_mean_pose": mse / 2, "over_floor": mse / 0.4, "groups": {}}
    return {"family": family, "setup": setup, "epochs": 3, "train_seconds": 60.0, "code_fingerprint": fp, "test": t}


def test_the_notebooks_summary_marks_models_of_older_code():
    current = code_fingerprint(CODE)
    res = {"models": {"blstm/speaker_A": scored("blstm", "speaker_A", 0.5, current)}}
    assert "speaker_A*" not in record.scale_summary(res, "blstm")
    res["models"]["blstm/speaker_B"] = scored("blstm", "speaker_B", 0.6, "0" * 16)
    older = record.scale_summary(res, "blstm")
    assert "speaker_B*" in older and "speaker_A*" not in older and "other training code" in older
    assert "no paper-scale results for cvae" in record.scale_summary(res, "cvae")


def test_the_lookahead_curve_reads_the_causal_models_beside_the_blstm():
    res = {"models": {"blstm/speaker_A": scored("blstm", "speaker_A", 0.5, ""),
                      "causal_L6/speaker_A": scored("causal_L6", "speaker_A", 0.55, ""),
                      "causal_L0/speaker_A": scored("causal_L0", "speaker_A", 0.6, "")}}
    curve = record.lookahead_curve(res)
    assert set(curve) == {"speaker_A"} and set(curve["speaker_A"]) == {"0", "6"}
    assert abs(curve["speaker_A"]["6"]["over_blstm"] - 1.1) < 1e-12
    text = record.lookahead_text(curve).splitlines()
    assert [line.split()[1] for line in text[1:]] == ["0", "6"]  # by look-ahead
    assert "no paper-scale causal models" in record.lookahead_text({})


def test_the_lookahead_ratio_has_a_paired_interval_on_the_shared_test_utterances():
    rng = np.random.default_rng(0)
    base = rng.uniform(50, 150, 40)  # per-utterance summed squared errors of the BLSTM, widely spread
    res = {"models": {"blstm/speaker_A": scored("blstm", "speaker_A", 0.5, ""),
                      "causal_L0/speaker_A": scored("causal_L0", "speaker_A", 0.55, ""),
                      "causal_L6/speaker_A": scored("causal_L6", "speaker_A", 0.55, "")}}
    ids = [f"u{i}" for i in range(40)]
    res["models"]["blstm/speaker_A"]["test"]["per_utterance"] = {"ids": ids, "sq": list(base), "values": [300] * 40}
    # L = 0: 10% above the BLSTM on every utterance, listed in another order and with one utterance the BLSTM lacks
    order = ids[::-1] + ["extra"]
    res["models"]["causal_L0/speaker_A"]["test"]["per_utterance"] = {
        "ids": order, "sq": [1.1 * base[int(u[1:])] for u in ids[::-1]] + [1e6], "values": [300] * 41}
    curve = record.lookahead_curve(res)["speaker_A"]
    lo, hi = curve["0"]["over_blstm_ci"]
    assert abs(lo - 1.1) < 1e-9 and abs(hi - 1.1) < 1e-9  # paired: the spread of the utterances cancels
    unpaired = [1.1 * rng.permutation(base)[i] for i in range(40)]  # the same values on other utterances
    res["models"]["causal_L0/speaker_A"]["test"]["per_utterance"] = {"ids": ids, "sq": unpaired, "values": [300] * 40}
    lo, hi = record.lookahead_curve(res)["speaker_A"]["0"]["over_blstm_ci"]
    assert hi - lo > 0.1  # not matched utterance by utterance: a wide interval
    assert curve["6"]["over_blstm_ci"] is None  # scored without per-utterance errors: no interval, and the text says so
    text = record.lookahead_text({"speaker_A": curve})
    assert "[1.100, 1.100]" in text and text.splitlines()[2].rstrip().endswith("1.100")


def _table(scale):
    return {"delta1": [scale] * 3, "delta2": [scale] * 3}


def _claims_record(listener_smoother: float):
    """A record with the paper's three families at known ratios to a recorded table of ones."""
    groups = ("speaker_A", "speaker_B", "listener_A", "listener_B")

    def model(family, setup, role, over, scale, group_mse=None):
        g = {x: {"table": _table(scale(x)), "mse": group_mse} for x in groups}
        t = {"mse": 0.5, "mse_ci": [0.45, 0.55], "over_mean_pose": over, "over_mean_pose_ci": [over - 0.05, over + 0.05],
             "groups": g}
        return {"family": family, "setup": setup, "role": role, "test": t}

    def blstm(x):
        return 0.9

    def prior(x):
        return 0.8 - (listener_smoother if x.startswith("listener") else 0.0)

    models = {}
    for s in ("speaker_A", "speaker_B", "listener_A", "listener_B", "speaker_AB", "listener_AB"):
        role = s.split("_")[0]
        models[f"blstm/{s}"] = model("blstm", s, role, 0.8 if role == "speaker" else 0.97, blstm, 0.25)
    for s in ("speaker_A", "speaker_B", "listener_AB"):
        models[f"prior_motion/{s}"] = model("prior_motion", s, s.split("_")[0], 0.8, prior)
    for s in ("speaker_AB", "listener_AB"):
        models[f"cvae/{s}"] = model("cvae", s, s.split("_")[0], 0.9, lambda x: 0.95)
    replicates = {g: [[[1.0 + 0.01 * j] * 3, [1.0 + 0.01 * j] * 3] for j in range(4)] for g in groups}
    return {"models": models, "evaluation": {"tables": {"test_recorded": {g: _table(1.0) for g in groups},
                                                        "test_true_alternative_replicates": replicates}}}


def test_the_claims_hold_only_past_their_criterion():
    rows = {r["claim"]: r for r in record.claim_table(_claims_record(0.0))}
    assert rows["speech predicts the speaker's head"]["verdict"] == "holds"
    assert rows["speech predicts the listener's head"]["verdict"] == "does not hold"  # an interval reaches 1.02
    assert rows["Table 2 (BLSTM) a little smoother than recorded"]["verdict"] == "holds"  # median 0.9
    assert rows["Table 3 (prior motion) a little smoother than recorded"]["verdict"] == "holds"
    assert rows["prior motion smoother still for listeners"]["verdict"] == "does not hold"  # no difference at all
    assert rows["one actor's BLSTM beats both actors'"]["verdict"] == "does not hold"  # the same summed MSE
    assert rows["the CVAE closest to the recorded deltas"]["verdict"] == "holds"
    much = {r["claim"]: r for r in record.claim_table(_claims_record(0.2))}
    assert much["prior motion smoother still for listeners"]["verdict"] == "holds"  # 0.6 against 0.8
    assert much["Table 3 (prior motion) a little smoother than recorded"]["verdict"] == "does not hold"  # median 0.7
    text = record.format_claims(record.claim_table(_claims_record(0.0))).splitlines()
    assert len(text) == 1 + 8 and all(len(line) <= 100 for line in text)
    assert record.format_claims([]) == "no results at the paper's scale yet"


def test_a_role_difference_inside_the_truth_s_replicates_is_not_one():
    rec = _claims_record(0.0)
    diffs = record.replicate_role_differences(rec["evaluation"]["tables"]["test_true_alternative_replicates"],
                                              rec["evaluation"]["tables"]["test_recorded"])
    assert len(diffs) == 4 and max(abs(d) for d in diffs) < 1e-12  # listeners and speakers drawn alike


def test_the_floor_table_reads_each_part():
    t = {"over_floor": 1.2, "over_floor_ci": [1.1, 1.3], "over_floor_blind_to_bob_side": 1.1,
         "over_floor_blind_to_bob_side_ci": [1.0, 1.2],
         "over_floor_by_part": {"after it": {"over_floor": 1.15, "over_floor_ci": [1.1, 1.2]}}}
    text = record.floor_table({"models": {"blstm/speaker_A": {"test": t}}}).splitlines()
    assert len(text) == 2 and "1.20 [1.10, 1.30]" in text[1] and "1.15 [1.10, 1.20]" in text[1]
    assert text[1].rstrip().endswith("-")  # no figure after the first window blind to the bob's side
    assert "no paper-scale BLSTMs" in record.floor_table({"models": {}})
