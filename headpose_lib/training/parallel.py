"""Several models trained at once, each in its own process on one thread: the notebooks' models on two cores.

At the notebooks' sizes a second torch thread speeds a training run up by only a fifth, while a second run
beside it has the other core (`bench/bench_parallel.py`, notebook 07's CVAEs: speaker_AB in 51 s on one thread
and 43 s on two; speaker_AB and listener_AB in 55 s at once, one thread each, and 89 s in turn on two). So
`ensure_all` gives each job its own process with one thread, `workers` at a time. A job is a picklable call
that trains a model into the checkpoint cache (or finds it there), such as
`functools.partial(cache.ensure_cvae, corpus, setup, ...)`; afterwards the caller makes the same call in its
own process, which loads the checkpoint. A job always runs on one thread, whatever `workers` is, so its
weights do not depend on how many ran beside it. The workers are spawned, not forked: a script that calls
this (or `evaluation.scoring.ensure_models`) keeps its top-level work under `if __name__ == "__main__":`.

`Ahead` is the paper run's (`headpose paper --jobs N`): models trained ahead of a caller that records each one
as it lands, in its own order, while the workers train the next.

`ensure_setups` is the notebooks' use of it: one family's setups in workers, the combined setups (twice the data)
first so that the two cores finish together, then each loaded in the caller's process. Every notebook that needs
a model trains it this way, so a checkpoint holds the same weights whichever notebook happened to train it.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import time
import concurrent.futures
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from typing import Callable

from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import corpus_dir
from headpose_lib.corpus.splits import NoData
from headpose_lib.models.registry import SETUPS


def default_workers() -> int:
    """As many workers as the cores this process may use."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def _one_thread() -> None:
    """Worker start-up: one torch thread per process."""
    import torch
    torch.set_num_threads(1)


def _run(job: Callable) -> tuple[str, str | None, str] | None:
    """Run one job in a worker: None, or what went wrong as (kind, path, problem), which pickles as plain data."""
    try:
        job()
    except HeadposeError as e:
        return ("no data" if isinstance(e, NoData) else "error", e.path, e.problem)
    return None


def _outcome(future, what) -> tuple | None:
    """A job's result from its worker, or one line naming the job where the worker died (memory, a signal) or met
    a bug."""
    try:
        return future.result()
    except Exception as e:
        raise HeadposeError(None, f"training {what} in a worker process failed: {e!r}") from e


def ensure_all(jobs: list[Callable], workers: int | None = None, then: list[Callable] = ()) -> list[str | None]:
    """Run every job (training into the checkpoint cache), `workers` at once, each on one thread.

    The jobs in `then` start once all of `jobs` have finished (say, models trained on top of theirs), in the
    same worker processes. Returns per job None, or the problem of a setup without data (no error here: the
    caller's own call says so); any other bad input is raised as the worker met it.
    """
    if not jobs and not then:
        return []
    workers = min(max(len(jobs), len(then)), workers or default_workers())
    ctx = multiprocessing.get_context("spawn")  # no fork of a process that already runs torch threads
    notes = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_one_thread) as pool:
        for phase in (jobs, then):
            futures = [pool.submit(_run, job) for job in phase]
            for job, f in zip(phase, futures):
                out = _outcome(f, job)
                if out is not None and out[0] == "error":
                    raise HeadposeError(out[1], out[2])
                notes.append(None if out is None else out[2])
    return notes


def _one_thread_tied() -> None:
    """Worker start-up for `Ahead`: one torch thread, and (on Linux) ended with the process that started it."""
    _one_thread()
    if sys.platform.startswith("linux"):  # PR_SET_PDEATHSIG: a run killed outright leaves no trainer behind
        ctypes.CDLL(None).prctl(1, signal.SIGTERM)


def _timed(job: Callable) -> tuple[float, tuple[str, str | None, str] | None]:
    """Run one job in a worker: (its seconds, None or what went wrong as `_run` says it)."""
    t = time.perf_counter()
    out = _run(job)
    return time.perf_counter() - t, out


class Ahead:
    """Jobs run ahead of their caller in `workers` processes of one thread each, and waited for one by one.

    `keys` are started in their order as workers come free, each once `ready(key)` holds (a job that reads what
    the caller records of an earlier one waits for it); `job(key)` makes its picklable call. The caller takes each
    key's result with `wait`, in any order, and records it while the workers train the next ones.
    """

    def __init__(self, workers: int, keys: list, job: Callable, ready: Callable = lambda key: True):
        ctx = multiprocessing.get_context("spawn")
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_one_thread_tied)
        self._workers, self._queue, self._job, self._ready, self._running = workers, list(keys), job, ready, {}
        self.fill()

    def fill(self) -> None:
        """Start queued jobs, in order, while a worker is free and the next one is ready."""
        while (self._queue and sum(not f.done() for f in self._running.values()) < self._workers
               and self._ready(self._queue[0])):
            self._start(self._queue.pop(0))

    def _start(self, key) -> None:
        """Submit the job of `key` to the pool."""
        self._running[key] = self._pool.submit(_timed, self._job(key))

    def wait(self, key) -> float:
        """The seconds the job of `key` ran in its worker, once it has finished (started now if it had not been);
        meanwhile each worker that comes free takes the next job."""
        if key not in self._running:
            if key not in self._queue:
                raise KeyError(key)
            self._queue.remove(key)
            self._start(key)
        while not self._running[key].done():
            concurrent.futures.wait([f for f in self._running.values() if not f.done()],
                                    return_when=concurrent.futures.FIRST_COMPLETED)
            self.fill()
        secs, out = _outcome(self._running.pop(key), key)
        if out is not None:
            raise HeadposeError(out[1], out[2])
        self.fill()
        return secs

    def close(self) -> None:
        """Stop: nothing queued starts, and a job still training is ended (its checkpoints let a rerun resume)."""
        self._queue.clear()
        for p in list(getattr(self._pool, "_processes", {}).values()):
            p.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)


def largest_first(setups) -> list[str]:
    """The setups ordered by how many actors they pool, the combined ones first (stable otherwise)."""
    return sorted(setups, key=lambda s: -len(SETUPS[s][1]))


def setup_jobs(ensure: Callable, corpus, setups, *args) -> list[Callable]:
    """The jobs ensure(corpus, setup, *args, progress=False) of every setup for `ensure_all`, `largest_first`."""
    root = str(corpus_dir(corpus))
    return [partial(ensure, root, s, *args, progress=False) for s in largest_first(setups)]


def load_setups(ensure: Callable, corpus, setups, *args) -> tuple[dict, dict, dict]:
    """ensure(corpus, setup, *args) here for every setup, once its job has run: it finds the checkpoint and loads it.

    Returns (setup -> model, setup -> checkpoint, setup -> the problem of a setup without data).
    """
    root = str(corpus_dir(corpus))
    models, ckpts, problems = {}, {}, {}
    for s in setups:
        try:
            models[s], ckpts[s] = ensure(root, s, *args)
        except NoData as e:
            problems[s] = e.problem
    return models, ckpts, problems


def ensure_setups(ensure: Callable, corpus, setups, *args, workers: int | None = None) -> tuple[dict, dict, dict]:
    """Every setup of one family trained in workers (`setup_jobs`), then loaded here (`load_setups`)."""
    ensure_all(setup_jobs(ensure, corpus, setups, *args), workers)
    return load_setups(ensure, corpus, setups, *args)
