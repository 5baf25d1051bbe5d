"""Shared fixtures: a tiny synthetic corpus, generated once per test session."""

import shutil

import pytest

from headpose_lib.synthetic.generator import PROFILES, Profile, generate


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory):
    """A two-session corpus (about 80 s of conversation) in a temporary folder."""
    return generate(tmp_path_factory.mktemp("tiny") / "corpus", PROFILES["tiny"], seed=3)


@pytest.fixture(scope="session")
def faulty_corpus(tmp_path_factory):
    """A small corpus where a quarter of the utterances have a failed reconstruction."""
    prof = Profile("faulty", n_sessions=4, utterances_per_session=8, failure_rate=0.5)
    return generate(tmp_path_factory.mktemp("faulty") / "corpus", prof, seed=11)


@pytest.fixture()
def corpus_copy(tiny_corpus, tmp_path):
    """A writable copy of the tiny corpus without its derived folder, for breaking on purpose."""
    dst = tmp_path / "copy"
    shutil.copytree(tiny_corpus, dst, ignore=shutil.ignore_patterns("derived"))
    return dst
