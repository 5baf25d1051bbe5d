"""Training in worker processes: one thread each, the same weights as a one-thread run here, errors brought back."""

import os
import time
from functools import partial

import pytest
import torch

from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import checkpoints_dir
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.corpus.splits import NoData
from headpose_lib.features.store import ensure_features
from headpose_lib.models import cvae
from headpose_lib.models.blstm import BLSTMConfig
from headpose_lib.models.windows import WindowConfig
from headpose_lib.training import cache, parallel
from headpose_lib.training.protocol import TrainConfig

CFG = cvae.CVAEConfig(n_hidden=8, n_layers=1, n_encoder_hidden=8, span_k=5)
WCFG = WindowConfig(n_steps=32, span_k=5, hop=16)


def record_threads(path):
    """A job: write this process's id and torch thread count."""
    path.write_text(f"{os.getpid()} {torch.get_num_threads()}")


def record_slowly(path):
    """A job that takes a while before it writes its file."""
    time.sleep(0.3)
    record_threads(path)


def all_there(paths):
    """A job of the second phase: the first phase's files must all be written."""
    if not all(p.is_file() for p in paths):
        raise HeadposeError(None, "started before the first phase had finished")


def fail(kind):
    """A job that meets bad input (or a setup without data, or a bug)."""
    if kind == "no data":
        raise NoData("some/corpus", "setup speaker_AB has no train utterances")
    if kind == "bad":
        raise HeadposeError("some/file.wav", "sample rate 8000, expected 16000")
    raise RuntimeError("a bug")


def test_each_job_runs_in_its_own_process_on_one_thread_and_the_second_phase_after_the_first(tmp_path):
    paths = [tmp_path / f"{i}.txt" for i in range(3)]
    then = [partial(all_there, paths)] * 2  # would meet a missing file if it started with the slow first phase
    assert parallel.ensure_all([partial(record_slowly, p) for p in paths], workers=2, then=then) == [None] * 5
    seen = [p.read_text().split() for p in paths]
    assert all(threads == "1" for _, threads in seen)
    assert all(int(pid) != os.getpid() for pid, _ in seen)
    with pytest.raises(HeadposeError, match="before the first phase"):  # what a second phase started too early meets
        all_there(paths + [tmp_path / "missing.txt"])


def test_errors_come_back_with_their_file_and_problem():
    assert parallel.ensure_all([partial(fail, "no data")], workers=1) == ["setup speaker_AB has no train utterances"]
    with pytest.raises(HeadposeError, match=r"^some/file.wav: sample rate 8000") as e:
        parallel.ensure_all([partial(fail, "bad")], workers=1)
    assert e.value.path == "some/file.wav"
    with pytest.raises(HeadposeError, match="worker process failed.*a bug"):
        parallel.ensure_all([partial(fail, "bug")], workers=1)
    assert parallel.ensure_all([]) == []


def test_a_model_trained_in_a_worker_is_the_one_trained_here_on_one_thread(tiny_corpus, corpus_copy):
    tcfg = TrainConfig(max_epochs=2, seed=4)
    job = partial(cache.ensure_cvae, str(corpus_copy), "speaker_AB", WCFG, CFG, tcfg, 64, 1.0, False)
    parallel.ensure_all([job], workers=1)
    written = list((checkpoints_dir(corpus_copy) / "cvae").glob("speaker_AB-*/best.pt"))
    assert len(written) == 1, "the worker wrote the checkpoint"
    before = written[0].stat().st_mtime_ns
    trained_there, ck = job()  # found in the cache, not trained again
    assert len(ck["history"]) == 2 and written[0].stat().st_mtime_ns == before
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        here, _ = cache.ensure_cvae(tiny_corpus, "speaker_AB", WCFG, CFG, tcfg, 64, 1.0, False)
    finally:
        torch.set_num_threads(threads)
    for (name, a), b in zip(trained_there.state_dict().items(), here.state_dict().values()):
        assert torch.equal(a, b), name


def ensure_or_not(corpus, setup, tag, progress=True):
    """An ensure function: a setup without data for listener_B, else a model and checkpoint (setup, (tag, progress))."""
    if setup == "listener_B":
        raise NoData(corpus, f"setup {setup} has no train utterances")
    return setup, (tag, progress)


def test_the_combined_setups_start_first_and_every_setup_is_loaded_here():
    assert parallel.largest_first(["speaker_A", "listener_AB", "listener_B", "speaker_AB"]) == \
        ["listener_AB", "speaker_AB", "speaker_A", "listener_B"]
    jobs = parallel.setup_jobs(ensure_or_not, "some/corpus", ["speaker_A", "speaker_AB"], "x")
    assert [j.args[1:] for j in jobs] == [("speaker_AB", "x"), ("speaker_A", "x")]
    assert all(j.keywords == {"progress": False} for j in jobs)  # no progress bars from the workers
    models, ckpts, problems = parallel.load_setups(ensure_or_not, "some/corpus", ["speaker_A", "listener_B"], "x")
    assert models == {"speaker_A": "speaker_A"} and ckpts == {"speaker_A": ("x", True)}  # here, with its default progress
    assert problems == {"listener_B": "setup listener_B has no train utterances"}


def test_setups_train_in_the_workers_and_are_only_loaded_here(corpus_copy, monkeypatch):
    def no_training_here(*a, **k):
        raise AssertionError("trained in the calling process")

    ensure_prepared(corpus_copy), ensure_features(corpus_copy), ensure_splits(corpus_copy)  # as a notebook does first
    monkeypatch.setattr(cache, "train", no_training_here)  # the spawned workers do not see this
    tcfg = TrainConfig(max_epochs=1, seed=0)
    models, ckpts, problems = parallel.ensure_setups(cache.ensure_blstm, corpus_copy, ["speaker_A", "speaker_AB"], WCFG,
                                                    BLSTMConfig(n_hidden=4, n_layers=1, span_k=5), tcfg, 64)
    assert problems == {} and sorted(models) == sorted(ckpts) == ["speaker_A", "speaker_AB"]
    assert all(len(ck["history"]) == 1 and ck["path"].startswith(str(checkpoints_dir(corpus_copy)))
               for ck in ckpts.values())


def test_jobs_run_ahead_in_order_each_once_what_it_needs_is_recorded(tmp_path):
    paths = {k: tmp_path / f"{k}.txt" for k in "abc"}
    recorded = set()  # what the caller has taken with wait: "c" needs "a"'s
    ahead = parallel.Ahead(2, list("abc"), lambda k: partial(record_slowly, paths[k]),
                           ready=lambda k: k != "c" or "a" in recorded)
    try:
        assert ahead.wait("a") >= 0.3 and paths["a"].is_file()
        assert not paths["c"].exists()  # it could not start before "a" was recorded
        recorded.add("a")
        ahead.fill()
        for k in "bc":
            assert ahead.wait(k) >= 0.3
    finally:
        ahead.close()
    seen = [paths[k].read_text().split() for k in "abc"]
    assert all(threads == "1" and int(pid) != os.getpid() for pid, threads in seen)
    with pytest.raises(KeyError):
        ahead.wait("d")


def record_after(path, seconds):
    """A job that writes its file after `seconds`."""
    time.sleep(seconds)
    path.write_text(str(time.time()))


def test_a_worker_that_comes_free_takes_the_next_job_while_the_caller_waits(tmp_path):
    paths = {k: tmp_path / f"{k}.txt" for k in "abc"}
    seconds = {"a": 4.0, "b": 0.2, "c": 0.2}  # b ends long before a; c should take its worker meanwhile
    ahead = parallel.Ahead(2, list("abc"), lambda k: partial(record_after, paths[k], seconds[k]))
    try:
        ahead.wait("a")
        assert paths["c"].is_file() and float(paths["c"].read_text()) < float(paths["a"].read_text())
        assert ahead.wait("b") < 4.0 and ahead.wait("c") < 4.0
    finally:
        ahead.close()


def test_a_job_run_ahead_brings_its_error_back_and_close_ends_the_others(tmp_path):
    ahead = parallel.Ahead(2, ["bad", "slow"], lambda k: partial(fail, "bad") if k == "bad" else partial(
        time.sleep, 300))
    try:
        with pytest.raises(HeadposeError, match=r"^some/file.wav: sample rate 8000"):
            ahead.wait("bad")
    finally:
        t = time.perf_counter()
        ahead.close()
    assert time.perf_counter() - t < 60  # the 300 s job is ended (or never started), not waited for
