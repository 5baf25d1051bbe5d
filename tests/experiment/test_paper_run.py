"""`headpose paper`: the run end to end at toy sizes, its resumption, its report, the committed results' format and models."""

import json
import shutil

import numpy as np
import pytest
import torch

from headpose_lib.experiment import paper_run as paper
from headpose_lib.app.cli import main
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import relative
from headpose_lib.synthetic.generator import Profile, generate
from headpose_lib.training.cache import load_model
from headpose_lib.training.checkpoint import load_checkpoint

TOY = paper.PaperConfig(n_steps=32, span_k=3, train_hop=16, n_hidden=8, speaker_blstm_hidden=10, n_motion_hidden=4, n_prior=8,
                        n_encoder_hidden=8, batch_size=64, autocast=None, max_epochs=1, n_samples=2,
                        n_alternatives=3, n_boot=20)


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    """A whole run on a small corpus: 11 toy models, our 2 CVAEs and their 2 speech priors, 10 causal ones, their
    scores, evaluation and report."""
    root = tmp_path_factory.mktemp("paper")
    corpus = generate(root / "corpus", Profile("toy", n_sessions=8, utterances_per_session=10), seed=5)
    out = root / "results"
    res = paper.run(corpus, out, TOY, progress=False)
    return corpus, out, res


def test_every_model_is_trained_scored_and_shipped(toy_run):
    corpus, out, res = toy_run
    assert sorted(res["models"]) == sorted(f"{f}/{s}" for f, s in paper.MODELS + paper.OURS + paper.LIVE)
    assert len(paper.MODELS) == 11 and len(paper.OURS) == 4 and len(paper.LIVE) == 10
    for key, e in res["models"].items():
        assert e["settings"] == TOY.training_settings(e["family"], e["setup"]) and e["wall_s"] > 0 and e["epochs"] == 1
        assert ("speaker_blstm_hidden" in e["settings"]) == (key in ("blstm/speaker_A", "blstm/speaker_B", "blstm/speaker_AB"))
        assert ("listener_cvae_layers" in e["settings"]) == (key == "cvae/listener_AB")
        assert e["corpus_fingerprint"] == res["corpus"]["fingerprint"] and len(e["code_fingerprint"]) == 16
        # our families' fingerprints add their own modules
        code = paper.LIVE_CODE if e["family"].startswith("causal_L") else {
            "sequence_cvae": paper.OURS_CODE, "speech_prior": paper.PRIOR_CODE}.get(e["family"], paper.CODE)
        assert e["code_fingerprint"] == paper.code_fingerprint(code)
        shipped = load_checkpoint(out / e["checkpoint"])
        assert shipped["optimizer"] is None and "rng" not in shipped
        assert {v.dtype for v in shipped["state_dict"].values() if v.is_floating_point()} == {torch.float16}
        model, ckpt = load_model(out / e["checkpoint"])  # float16 weights load into a float32 model
        assert {p.dtype for p in model.parameters()} == {torch.float32}
        if e["family"] == "blstm":  # the speaker BLSTMs have their own width
            assert ckpt["model_config"]["n_hidden"] == (10 if e["role"] == "speaker" else 8)
        if e["family"] == "cvae":  # the listener CVAE has its own decoder depth
            assert ckpt["model_config"]["n_layers"] == (2 if e["role"] == "speaker" else 1)
    saved = json.loads((out / "results.json").read_text())
    assert saved["format"] == paper.FORMAT and saved["models"].keys() == res["models"].keys()
    assert saved["corpus"]["path"] == relative(corpus)  # no absolute path in the record


def test_the_numbers_are_the_shipped_models(toy_run):
    corpus, out, res = toy_run
    scored = [e for e in res["models"].values() if "mse" in e["test"]]
    assert scored, "the toy corpus has test utterances for some setups"
    for e in scored:
        t = e["test"]
        assert t["mse_ci"][0] <= t["mse"] <= t["mse_ci"][1]
        per = t["per_utterance"]  # what a paired comparison of two models on these utterances needs
        assert len(per["ids"]) == len(set(per["ids"])) == len(per["sq"]) == len(per["values"])
        assert sum(per["sq"]) / sum(per["values"]) == pytest.approx(t["mse"], rel=1e-5)
        assert t["over_mean_pose"] == pytest.approx(t["mse"] / t["mean_pose_mse"])
        assert t["over_floor"] == pytest.approx(t["mse"] / t["floor_mse"]) and t["floor_mse"] > 0
        parts = [v["over_floor"] for v in t["over_floor_by_part"].values()]  # first window, after it
        assert min(parts) <= t["over_floor"] * (1 + 1e-9) and t["over_floor"] <= max(parts) * (1 + 1e-9)
        if e["role"] == "speaker":  # the floor blind to the yaw bob's side
            assert t["over_floor_blind_to_bob_side"] == pytest.approx(t["mse"] / t["floor_blind_to_bob_side_mse"])
            blind = [v["over_floor_blind_to_bob_side"] for v in t["over_floor_by_part"].values()
                     if "over_floor_blind_to_bob_side" in v]  # a part whose estimate came out positive
            assert blind, "a speaker model's parts are scored against the blind floor too"
            if len(blind) == 2:  # the whole is a weighted mean of its parts
                b = t["over_floor_blind_to_bob_side"]
                assert min(blind) <= b * (1 + 1e-9) and b <= max(blind) * (1 + 1e-9)
        else:
            assert "over_floor_blind_to_bob_side" not in t
        if e["family"] in ("cvae", "sequence_cvae", "speech_prior"):  # one sample is a draw; their mean, the prediction
            ms = t["mean_of_samples"]
            assert ms["n_samples"] == TOY.n_samples and ms["mse_ci"][0] <= ms["mse"] <= ms["mse_ci"][1]
            assert ms["over_mean_pose"] == pytest.approx(ms["mse"] / t["mean_pose_mse"])
        else:
            assert "mean_of_samples" not in t


def test_the_evaluation_and_report_are_written(toy_run):
    corpus, out, res = toy_run
    ev = res["evaluation"]
    assert set(ev["summary"]) == {"speaker", "listener"} and "mean pose" in ev["summary"]["speaker"]
    mse = ev["summary"]["speaker"]["BLSTM"]["MSE"]
    assert mse["ci"] is None or mse["ci"][0] <= mse["value"] <= mse["ci"][1]
    report = (out / "REPORT.md").read_text()
    assert "## The paper's claims at this scale" in report and "| claim |" in report
    scored_cvae = [k for k, e in res["models"].items() if e["family"] == "cvae" and "mse" in e["test"]]
    assert "CVAE (ours)" in ev["summary"]["speaker"] and "| our CVAE (speech prior) |" in report
    assert "| our sequence CVAE, AR(1) prior |" in report and "| our CVAE |" in report  # the goals, the delta table
    if any("over_floor_blind_to_bob_side" in res["models"].get(f"blstm/{s}", {}).get("test", {}).get("over_floor_by_part", {})
           .get("after it", {}) for s in ("speaker_A", "speaker_B")):
        assert "the floor after the first window and blind to the yaw bob's side" in report
    n_true = len(next(iter(ev["tables"]["test_true_alternative_replicates"].values())))
    assert n_true == TOY.n_alternatives and f"over {min(TOY.n_samples, n_true)} replicates:" in report
    for k in scored_cvae:  # the claims read the mean of its samples
        assert f"{k} (mean of samples)" in report
        assert f"| {k} |" in report and report.split(f"| {k} |")[1].split("\n")[0].count("[") == 3  # and its own column
    assert "conditional mean" in ev["summary"]["speaker"] and "mismatch / MSE" in ev["summary"]["speaker"]["BLSTM"]
    assert "## Notebook 08's summary, speakers" in report and "| mean pose |" in report
    assert f"corpus `{relative(corpus)}`" in report and "`/" not in report  # no absolute path
    assert (out / "mse_over_floor.png").is_file()
    curve = res["live"]
    assert set(curve) <= {"speaker_A", "listener_A"} and curve, "the toy corpus tests some causal setup"
    for setup, by_l in curve.items():
        assert set(by_l) == {"0", "3", "6", "15", "30"}
        for L, r in by_l.items():
            t, b = res["models"][f"causal_L{L}/{setup}"]["test"], res["models"][f"blstm/{setup}"]["test"]
            assert r["over_blstm"] == pytest.approx(t["mse"] / b["mse"]) and r["mse"] == t["mse"]
            lo, hi = r["over_blstm_ci"]  # paired on the setup's test utterances, which both models scored
            assert lo <= hi and set(t["per_utterance"]["ids"]) == set(b["per_utterance"]["ids"])
    assert "## A live head: causal models by look-ahead" in report


def test_a_current_model_is_not_trained_again(toy_run, tmp_path):
    corpus, out, res = toy_run
    copy = tmp_path / "results"
    shutil.copytree(out, copy)
    before = {p.name: p.stat().st_mtime_ns for p in (copy / "models").iterdir()}
    again = paper.run(corpus, copy, TOY, evaluate=False, progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in (copy / "models").iterdir()} == before  # nothing re-shipped
    assert again["models"] == res["models"]
    changed = paper.PaperConfig(**{**TOY.__dict__, "n_hidden": 6})
    entry = res["models"]["blstm/speaker_A"]
    assert not paper.is_current(entry, changed, res["corpus"]["fingerprint"], entry["code_fingerprint"],
                                copy / entry["checkpoint"])  # other settings: trained again
    wider = paper.PaperConfig(**{**TOY.__dict__, "speaker_blstm_hidden": 12})  # trains the speaker BLSTMs again, only
    again = {k for k, e in res["models"].items() if not paper.is_current(
             e, wider, res["corpus"]["fingerprint"], e["code_fingerprint"], copy / e["checkpoint"])}
    assert again == {"blstm/speaker_A", "blstm/speaker_B", "blstm/speaker_AB"}
    deeper = paper.PaperConfig(**{**TOY.__dict__, "listener_cvae_layers": 2})  # trains the listener CVAE again, only
    again = {k for k, e in res["models"].items() if not paper.is_current(
             e, deeper, res["corpus"]["fingerprint"], e["code_fingerprint"], copy / e["checkpoint"])}
    assert again == {"cvae/listener_AB"}


def test_no_evaluation_while_a_model_of_the_paper_is_stale(toy_run, tmp_path, capsys):
    corpus, out, res = toy_run
    copy = tmp_path / "results"
    shutil.copytree(out, copy)
    rec = json.loads((copy / "results.json").read_text())
    rec["models"]["blstm/listener_B"]["corpus_fingerprint"] = "another corpus"
    (copy / "results.json").write_text(json.dumps(rec))
    before = (copy / "REPORT.md").stat().st_mtime_ns
    again = paper.run(corpus, copy, TOY, only=[], progress=False)  # trains nothing, so the stale model stays
    assert "no evaluation yet: 1 of the paper's 11 models are not current (blstm/listener_B)" in capsys.readouterr().out
    assert (copy / "REPORT.md").stat().st_mtime_ns == before
    assert again["models"]["blstm/listener_B"]["corpus_fingerprint"] == "another corpus"


def test_the_report_is_written_again_from_results_alone(toy_run, tmp_path, capsys):
    _, out, _ = toy_run
    copy = tmp_path / "results"
    shutil.copytree(out, copy)
    before = {p.name: p.stat().st_mtime_ns for p in (copy / "models").iterdir()}
    (copy / "REPORT.md").write_text("stale")
    main(["paper", "--out", str(copy), "--report-only"])
    assert (copy / "REPORT.md").read_text() == (out / "REPORT.md").read_text()  # the run's report, from its numbers
    assert paper.load_results(copy) == paper.load_results(out)
    assert {p.name: p.stat().st_mtime_ns for p in (copy / "models").iterdir()} == before  # no model touched
    assert "written from" in capsys.readouterr().out
    empty = tmp_path / "empty"
    paper.save_results({"format": paper.FORMAT, "version": paper.VERSION, "models": {}}, empty)
    with pytest.raises(HeadposeError, match="no evaluation yet"):
        paper.rewrite_report(empty)


def test_a_speech_prior_is_fitted_to_the_committed_cvae(toy_run, tmp_path):
    """A fresh clone has no checkpoint cache: the speech prior reads the shipped CVAE, which is not trained again."""
    from headpose_lib.models import speech_prior
    corpus, out, res = toy_run
    fresh, copy = tmp_path / "corpus", tmp_path / "results"
    shutil.copytree(corpus, fresh, ignore=shutil.ignore_patterns("checkpoints"))
    shutil.copytree(out, copy)
    landed = paper.load_results(copy)
    for s in speech_prior.SETUPS:  # as if the priors had not landed yet
        del landed["models"][f"speech_prior/{s}"]
        (copy / "models" / f"speech_prior-{s}.pt").unlink()
    paper.save_results(landed, copy)
    again = paper.run(fresh, copy, TOY, only=[f"speech_prior/{s}" for s in speech_prior.SETUPS], evaluate=False,
                      progress=False)
    assert sorted(p.name for p in (fresh / "derived" / "checkpoints").iterdir()) == ["speech_prior"]
    for s in speech_prior.SETUPS:
        cvae_entry = res["models"][f"sequence_cvae/{s}"]
        prior = load_checkpoint(copy / again["models"][f"speech_prior/{s}"]["checkpoint"])
        shipped = load_checkpoint(copy / cvae_entry["checkpoint"])
        assert prior["extra"]["cvae"] == cvae_entry["run_folder"]  # keyed as a prior fitted from the cache is
        assert all(torch.equal(prior["state_dict"][f"cvae.{k}"], v) for k, v in shipped["state_dict"].items())


def test_short_model_names(toy_run, tmp_path):
    corpus, out, res = toy_run
    assert paper.resolve_model("paper:speaker_A", out) == out / "models" / "blstm-speaker_A.pt"
    assert paper.resolve_model("paper:cvae/listener_AB", out) == out / "models" / "cvae-listener_AB.pt"
    assert paper.resolve_model("paper:sequence_cvae/speaker_AB", out) == out / "models" / "sequence_cvae-speaker_AB.pt"
    with pytest.raises(HeadposeError, match="no paper model"):
        paper.resolve_model("paper:cvae/speaker_A", out)
    with pytest.raises(HeadposeError, match="not trained yet"):
        paper.resolve_model("paper:speaker_A", tmp_path)
    assert paper.resolve_model("paper:causal/listener_A", out) == out / "models" / "causal_L6-listener_A.pt"
    assert paper.resolve_model("paper:causal/listener_A", out, lookahead=0) == out / "models" / "causal_L0-listener_A.pt"
    with pytest.raises(HeadposeError, match="with look-ahead 4"):
        paper.resolve_model("paper:causal/listener_A", out, lookahead=4)
    with pytest.raises(HeadposeError, match="bidirectional"):
        paper.resolve_model("paper:speaker_A", out, lookahead=6)


def test_predict_takes_a_short_name(toy_run, tmp_path, monkeypatch, capsys):
    corpus, out, res = toy_run
    monkeypatch.setattr(paper, "RESULTS", out)
    wav = next((corpus / "sessions").iterdir()) / "audio_A.wav"
    assert main(["predict", str(wav), "--model", "paper:speaker_AB", "--role", "speaker",
                 "--out", str(tmp_path / "head.npz"), "--quiet"]) == 0
    assert (tmp_path / "head.npz").is_file()
    from headpose_lib.app.export import read_motion_samples
    picked = {}
    for name, model in (("default", []), ("ours", ["--model", "paper:speech_prior/listener_AB"]),
                        ("AR(1)", ["--model", "paper:sequence_cvae/listener_AB"]),
                        ("paper", ["--model", "paper:cvae/listener_AB"])):  # samples come from our CVAE by default
        assert main(["predict", str(wav), *model, "--role", "listener", "--samples", "2",
                     "--out", str(tmp_path / f"{name}.npz"), "--quiet"]) == 0
        picked[name] = read_motion_samples(tmp_path / f"{name}.npz")
    assert picked["default"].shape[0] == 2 and np.array_equal(picked["default"], picked["ours"])
    assert not np.allclose(picked["default"], picked["paper"]) and not np.allclose(picked["default"], picked["AR(1)"])
    assert main(["predict", str(wav), "--role", "speaker", "--out", str(tmp_path / "one.npz"), "--quiet"]) == 0
    np.testing.assert_array_equal(read_motion_samples(tmp_path / "one.npz"), read_motion_samples(tmp_path / "head.npz"))
    # our CVAE of a role not shipped yet: the default samples the paper's CVAE instead, and says so
    monkeypatch.setattr(paper, "RESULTS", tmp_path / "partial")
    shutil.copytree(out, tmp_path / "partial")
    (tmp_path / "partial" / "models" / "speech_prior-listener_AB.pt").unlink()
    assert main(["predict", str(wav), "--role", "listener", "--samples", "2", "--out", str(tmp_path / "fb.npz"), "--quiet"]) == 0
    assert "not shipped yet" in capsys.readouterr().err
    np.testing.assert_array_equal(read_motion_samples(tmp_path / "fb.npz"), picked["paper"])


COMMITTED = paper.RESULTS / "results.json"


@pytest.mark.skipif(not COMMITTED.is_file(), reason="no committed paper-scale results yet")
def test_committed_results_match_the_format_and_their_models_predict():
    res = paper.load_results()
    assert set(res["models"]) <= {f"{f}/{s}" for f, s in paper.MODELS + paper.OURS + paper.LIVE}
    for key, e in res["models"].items():
        assert {"settings", "commit", "corpus_fingerprint", "code_fingerprint", "wall_s", "train_seconds", "test"} <= set(e)
        path = paper.RESULTS / e["checkpoint"]
        assert path.stat().st_size < 2 * 1024 * 1024, f"{path} is over 2 MB"
        model, ckpt = load_model(path)
        assert ckpt["extra"]["role"] == e["role"]
        features = np.random.default_rng(0).standard_normal((300, 40)).astype(np.float32)
        from headpose_lib.app.predict import predict_features
        out = predict_features(model, ckpt, features)
        assert out.shape[-2:] == (300, 3) and np.isfinite(out).all()


def test_a_model_trained_again_keeps_its_place():
    models = {"causal_L6/listener_A": 1, "other/model": 2, "cvae/listener_AB": 3, "blstm/speaker_A": 4}
    assert list(paper.in_run_order(models)) == ["blstm/speaker_A", "cvae/listener_AB", "causal_L6/listener_A", "other/model"]


def test_a_model_of_code_listed_as_training_the_same_stays_current(tmp_path):
    from headpose_lib.training import fingerprint
    cfg, checkpoint = paper.PaperConfig(), tmp_path / "blstm-speaker_A.pt"
    checkpoint.write_bytes(b"a shipped model")
    now = paper.code_fingerprint(paper.CODE)
    entry = {"family": "blstm", "setup": "speaker_A", "settings": cfg.training_settings("blstm", "speaker_A"),
             "corpus_fingerprint": "corpus"}
    assert fingerprint.SAME_TRAINING.get(now), "the checkout's CODE fingerprint lists no earlier code"
    for fp, current in [(now, True), *((old, True) for old in fingerprint.SAME_TRAINING[now]),
                        ("0123456789abcdef", False), (None, False)]:
        assert paper.is_current({**entry, "code_fingerprint": fp}, cfg, "corpus", now, checkpoint) is current, fp
    assert not paper.is_current({**entry, "code_fingerprint": now}, cfg, "corpus", now, tmp_path / "missing.pt")


@pytest.mark.skipif(not COMMITTED.is_file(), reason="no committed paper-scale results yet")
def test_the_committed_models_code_is_the_checkouts_or_trains_the_same():
    from headpose_lib.training.fingerprint import same_training
    fps = {files: paper.code_fingerprint(files) for files in (paper.CODE, paper.LIVE_CODE, paper.OURS_CODE,
                                                              paper.PRIOR_CODE)}
    for record in sorted(paper.RESULTS.parent.glob("paper*/results.json")):  # results/paper and its other runs
        for key, e in paper.load_results(record.parent)["models"].items():
            assert same_training(e["code_fingerprint"], paper.fingerprint_of(e["family"], fps)), f"{record}: {key}"


def test_the_device_is_checked_before_anything_is_made(tmp_path, capsys):
    assert main(["paper", "--corpus", str(tmp_path / "corpus"), "--out", str(tmp_path / "out"), "--device", "tpu"]) == 2
    assert "--device tpu: give cpu, cuda or cuda:N" in capsys.readouterr().err
    assert not (tmp_path / "corpus").exists() and not (tmp_path / "out").exists()


def paper_on_ranks(corpus, out) -> tuple[int, list]:
    """On every rank: `headpose paper`'s run of one model; the models of the record each rank ends with."""
    res = paper.run(corpus, out, TOY, only=["blstm/speaker_A"], evaluate=False, progress=False)
    return paper.distributed.world()[0], sorted(res["models"])


def test_two_processes_train_a_paper_model_that_rank_0_ships(tiny_corpus, tmp_path):
    corpus = shutil.copytree(tiny_corpus, tmp_path / "corpus", ignore=shutil.ignore_patterns("checkpoints"))
    (r0, models0), (r1, _) = paper.distributed.spawn(2, paper_on_ranks, corpus, tmp_path / "two")
    assert (r0, r1, models0) == (0, 1, ["blstm/speaker_A"])
    entry = paper.load_results(tmp_path / "two")["models"]["blstm/speaker_A"]
    run = corpus / "derived" / "checkpoints" / "blstm" / entry["run_folder"] / "best.pt"
    assert [r["processes"] for r in load_checkpoint(run)["history"]] == [2]
    one = paper.run(corpus, tmp_path / "one", TOY, only=["blstm/speaker_A"], evaluate=False, progress=False)
    assert one["models"]["blstm/speaker_A"]["run_folder"] == entry["run_folder"]  # the same run: loaded, not trained
    assert (tmp_path / "two" / entry["checkpoint"]).is_file()


def test_bfloat16_on_a_cpu_without_it_is_refused_before_anything_is_made(tmp_path, monkeypatch):
    bf16 = paper.PaperConfig(**{**TOY.__dict__, "autocast": "bf16"})
    monkeypatch.setattr(paper, "cpu_has_bf16", lambda: False)
    with pytest.raises(HeadposeError, match="autocast 'bf16': this CPU has no bfloat16 support"):
        paper.run(tmp_path / "corpus", tmp_path / "out", bf16, device="cpu", progress=False)
    assert not (tmp_path / "corpus").exists() and not (tmp_path / "out").exists()
    paper.check_precision(TOY, "cpu")  # float32 runs anywhere
    monkeypatch.setattr(paper, "cpu_has_bf16", lambda: True)
    paper.check_precision(bf16, "cpu")  # a CPU with bfloat16 kernels
    assert paper.PaperConfig().autocast is None  # the run's default: float32 on every machine


def test_the_status_says_which_models_count_and_why_the_others_do_not(toy_run, tmp_path, capsys):
    from headpose_lib.experiment.paper_status import status_text
    _, out, res = toy_run
    n = len(paper.MODELS + paper.OURS + paper.LIVE)
    text = status_text(out, TOY)
    assert f"{n} of {n} models current" in text and "evaluation and REPORT.md: written at commit" in text
    assert "speaker_A      0    0" in text  # the look-ahead curve, as notebook 10 prints it
    copy = tmp_path / "results"
    shutil.copytree(out, copy)
    rec = json.loads((copy / "results.json").read_text())
    rec["models"]["blstm/speaker_B"]["code_fingerprint"] = "0" * 16
    rec["models"]["blstm/listener_B"]["corpus_fingerprint"] = "another corpus"
    del rec["models"]["cvae/speaker_AB"], rec["evaluation"]
    (copy / "results.json").write_text(json.dumps(rec))
    (copy / rec["models"]["blstm/listener_AB"]["checkpoint"]).unlink()
    lines = {line.split()[0]: line for line in status_text(copy, TOY).splitlines() if line.split()}
    assert "older training code" in lines["blstm/speaker_B"] and "other corpus" in lines["blstm/listener_B"]
    assert "not yet" in lines["cvae/speaker_AB"] and "checkpoint missing" in lines["blstm/listener_AB"]
    assert "current" in lines["blstm/speaker_A"] and "/ floor" in lines["blstm/speaker_A"]
    assert f"{n - 4} of {n} models current" in status_text(copy, TOY)
    assert "not yet (4 of the paper's 11 models to go)" in status_text(copy, TOY)
    rec["models"]["blstm/speaker_A"]["code_fingerprint"] = "0" * 16  # the curve reads current models alone
    (copy / "results.json").write_text(json.dumps(rec))
    curve = status_text(copy, TOY).split("the look-ahead curve so far")[1]
    assert "speaker_A      0" in curve and curve.split("speaker_A      0")[1].split("\n")[0].rstrip().endswith("-")
    assert "other settings" in status_text(copy).splitlines()[3]  # the toy sizes are not the paper's
    assert main(["paper", "--status", "--out", str(tmp_path / "none")]) in (None, 0)
    said = capsys.readouterr().out
    assert f"0 of {n} models current" in said and "no paper-scale causal models yet" in said
    assert not (tmp_path / "none").exists()  # nothing is made


def test_models_trained_ahead_in_workers_are_the_ones_one_process_trains(toy_run, tmp_path):
    """--jobs 2: a sequence CVAE and its speech prior per setup, the prior started once its CVAE is recorded;
    on one thread each, the same weights and scores as the toy run's one process."""
    from headpose_lib.models import speech_prior
    corpus, out, res = toy_run
    fresh, copy = tmp_path / "corpus", tmp_path / "results"
    shutil.copytree(corpus, fresh, ignore=shutil.ignore_patterns("checkpoints"))
    shutil.copytree(out, copy)
    landed, names = paper.load_results(copy), []
    for s in speech_prior.SETUPS:
        for family in ("sequence_cvae", "speech_prior"):
            del landed["models"][f"{family}/{s}"]
            names.append(f"{family}/{s}")
    paper.save_results(landed, copy)
    again = paper.run(fresh, copy, TOY, only=names, evaluate=False, progress=False, jobs=2)
    assert torch.get_num_threads() == 1  # as make test runs it: the toy run's models were trained on one thread too
    for name in names:
        new, old = again["models"][name], res["models"][name]
        assert new["threads"] == 1 and new["run_folder"] == old["run_folder"]
        assert new["test"]["mse"] == old["test"]["mse"] and new["best_val_loss"] == old["best_val_loss"]
    for s in speech_prior.SETUPS:
        prior = load_checkpoint(copy / again["models"][f"speech_prior/{s}"]["checkpoint"])
        assert prior["extra"]["cvae"] == again["models"][f"sequence_cvae/{s}"]["run_folder"]


def test_jobs_is_checked_before_anything_is_made(tmp_path, capsys):
    assert main(["paper", "--corpus", str(tmp_path / "corpus"), "--out", str(tmp_path / "out"), "--jobs", "0"]) == 2
    assert "--jobs 0: give 1 or more" in capsys.readouterr().err
    assert not (tmp_path / "corpus").exists() and not (tmp_path / "out").exists()


def test_a_corpus_of_another_generator_version_is_refused_before_anything_is_trained(tiny_corpus, tmp_path):
    corpus = shutil.copytree(tiny_corpus, tmp_path / "corpus", ignore=shutil.ignore_patterns("checkpoints"))
    gen = corpus / "truth" / "generator.json"
    gen.write_text(json.dumps({**json.loads(gen.read_text()), "generator_version": 1}))
    with pytest.raises(HeadposeError, match="made by generator version 1, this code draws version") as e:
        paper.run(corpus, tmp_path / "out", TOY, progress=False)
    assert e.value.path == str(gen)
    assert not (tmp_path / "out").exists() and not (corpus / "derived" / "checkpoints").exists()
