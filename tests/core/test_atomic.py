"""Atomic writes under fault injection: a write that fails midway leaves the old file or nothing, and no temporary."""

import json

import numpy as np
import pytest
import torch

from headpose_lib.app.export import write_motion
from headpose_lib.core import atomic
from headpose_lib.corpus.audio import write_wav
from headpose_lib.corpus.load import Utterance, write_utterances
from headpose_lib.training.checkpoint import save_checkpoint
from tests.faults import full_disk, snapshot

LIMIT = 64 * 1024  # full_disk's default: bytes one file may take; every content below is larger


def _model(version):
    """A linear layer whose weights are all `version` (about 270 KB of weights)."""
    m = torch.nn.Linear(256, 256)
    torch.nn.init.constant_(m.weight, version)
    return m


# name -> (file name, write(path, version)); each version's content is larger than LIMIT and differs from the others
WRITERS = {
    "write_text": ("a.txt", lambda p, v: atomic.write_text(p, f"{v}\n" * 60000)),
    "save_npy": ("a.npy", lambda p, v: atomic.save_npy(p, np.full(20000, v, dtype=np.float64))),
    "save_npz": ("a.npz", lambda p, v: atomic.save_npz(p, x=np.random.default_rng(v).normal(size=20000))),
    "checkpoint": ("a.pt", lambda p, v: save_checkpoint(p, _model(v), {"n": 256})),
    "wav": ("a.wav", lambda p, v: write_wav(p, np.random.default_rng(v).normal(0, 0.1, 80000))),
    "motion csv": ("a.csv", lambda p, v: write_motion(p, np.full((2000, 3), float(v)))),
    "motion npz": ("a.npz", lambda p, v: write_motion(p, np.random.default_rng(v).normal(size=(9000, 3)))),
    "motion bvh": ("a.bvh", lambda p, v: write_motion(p, np.full((3, 2000, 3), float(v)))),  # three files, all or none
    "utterances": ("u.csv", lambda p, v: write_utterances(p, [Utterance(f"s000_{i:05d}", "s000", "AB"[i % 2],
                                                                        100 * i, 100 * i + 60 + v)
                                                              for i in range(3000)])),
}


@pytest.mark.parametrize("name", WRITERS)
def test_a_write_that_fails_midway_keeps_the_old_file_and_leaves_no_temporary(name, tmp_path):
    filename, write = WRITERS[name]
    write(tmp_path / filename, 1)
    before = snapshot(tmp_path)
    assert before and all(len(b) > LIMIT for b in before.values())  # so the full disk stops each write midway
    with full_disk(), pytest.raises((OSError, RuntimeError)):
        write(tmp_path / filename, 2)
    assert snapshot(tmp_path) == before  # the old complete file(s), nothing half-written, no temporary left
    write(tmp_path / filename, 2)
    assert set(snapshot(tmp_path)) == set(before) and snapshot(tmp_path) != before  # the disk is fine again


@pytest.mark.parametrize("name", WRITERS)
def test_a_first_write_that_fails_midway_leaves_nothing(name, tmp_path):
    filename, write = WRITERS[name]
    with full_disk(), pytest.raises((OSError, RuntimeError)):
        write(tmp_path / filename, 1)
    assert snapshot(tmp_path) == {}


@pytest.mark.parametrize("exists", [False, True])
def test_an_exception_inside_the_block_keeps_the_old_file(tmp_path, exists):
    target = tmp_path / "a.txt"
    if exists:
        target.write_text("old\n")
    with pytest.raises(KeyboardInterrupt), atomic.atomic_path(target) as tmp:
        with open(tmp, "w") as f:
            f.write("new, half of it")
            f.flush()
            raise KeyboardInterrupt  # an interrupt midway, after part of the file is on disk
    assert snapshot(tmp_path) == ({"a.txt": b"old\n"} if exists else {})


def test_the_file_appears_only_when_the_block_succeeds(tmp_path):
    target = tmp_path / "a.txt"
    with atomic.atomic_path(target) as tmp:
        tmp.write_text("new\n")
        assert not target.exists() and tmp.parent == tmp_path  # beside the target, so the rename is atomic
    assert snapshot(tmp_path) == {"a.txt": b"new\n"}


def test_a_missing_folder_is_refused_with_its_name(tmp_path):
    from headpose_lib.core.errors import HeadposeError
    with pytest.raises(HeadposeError, match="does not exist") as err:
        atomic.write_text(tmp_path / "no" / "a.txt", "x")
    assert str(tmp_path / "no") in str(err.value) and "\n" not in str(err.value)


def _folders(tmp_path):
    """A folder `new` holding f = "new" and a folder `target` holding f = "old"."""
    for name in ("new", "target"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "f").write_text("new" if name == "new" else "old")
    return tmp_path / "new", tmp_path / "target"


@pytest.mark.parametrize("exchange", [True, False])  # False: a system without an atomic exchange
def test_replace_folder_puts_the_new_folder_in_place_and_hands_back_the_old(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)
    new, target = _folders(tmp_path)
    atomic.replace_folder(new, target)
    assert snapshot(tmp_path) == {"target/f": b"new", "new/f": b"old"}
    atomic.replace_folder(new, tmp_path / "free")  # onto a free name
    assert snapshot(tmp_path) == {"target/f": b"new", "free/f": b"old"}


def test_replace_folder_without_an_exchange_puts_the_old_folder_back_when_the_rename_fails(tmp_path, monkeypatch):
    import os
    monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)
    new, target = _folders(tmp_path)
    rename, calls = os.rename, []

    def second_fails(a, b):
        calls.append(a)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        rename(a, b)

    monkeypatch.setattr(os, "rename", second_fails)
    with pytest.raises(OSError):
        atomic.replace_folder(new, target)
    assert snapshot(tmp_path) == {"target/f": b"old", "new/f": b"new"}


def test_a_bench_record_is_written_as_json_and_markdown_into_a_new_folder(tmp_path):
    path = atomic.write_record(tmp_path / "new" / "folder", "table", {"rows": [1, 2]}, "| a |\n")
    assert path == tmp_path / "new" / "folder" / "table.json"
    assert json.loads(path.read_text()) == {"rows": [1, 2]} and path.with_suffix(".md").read_text() == "| a |\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["table.json", "table.md"]  # no temporaries left
