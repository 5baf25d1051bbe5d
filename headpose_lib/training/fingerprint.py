"""Which training code a model was trained by: a hash of the modules its training runs, per family.

`make paper` records each model's code fingerprint in results/paper/results.json and trains a model again when
its fingerprint changes; docstrings and comments are left out of the hash, so rewording them retrains nothing.
The files are named by their path under headpose_lib/.

A change of the code that leaves one process's training as it is (say, a path for several processes beside it) need
not retrain anything: SAME_TRAINING lists, per fingerprint, those of earlier code whose single-process training gives
the same weights, and `same_training` accepts them. tests/training/test_fingerprint.py is the evidence: it trains a
tiny model of every family with the checkout's code and compares the weights, bit for bit, with
tests/training/data/same_training.npz, which the code of the fingerprints it records wrote.
"""

from __future__ import annotations

import ast
import hashlib

from headpose_lib.core.paths import REPO_ROOT

# the paper's families (blstm, prior_motion, cvae): the models, the protocol, the cache and the data they read
CODE = ("models/blstm.py", "models/prior_motion.py", "models/cvae.py", "models/windows.py", "training/protocol.py",
        "training/distributed.py", "training/cache.py", "features/filterbank.py", "features/store.py",
        "corpus/prepare.py", "corpus/splits.py")
LIVE_CODE = CODE + ("models/causal.py", "training/causal.py")                      # causal_L<L> (notebook 10)
OURS_CODE = CODE + ("models/sequence_cvae.py", "training/sequence_cvae.py")       # sequence_cvae (notebook 09)
PRIOR_CODE = OURS_CODE + ("models/speech_prior.py", "training/speech_prior.py")   # speech_prior (notebook 09)


# each group's fingerprints, newest first, all training as the newest does on one process (see above):
# protocol.train on several processes (training/distributed.py) and --device, one process training as before;
# then prepare's check of the track files (corpus/prepare.py `track_files`), which prepares the same poses;
# then scipy.signal imported where the Hamming window is made (features/filterbank.py), the same window
LINEAGE: dict[str, tuple[str, ...]] = {
    "CODE": ("522b56620e7353a6", "b76fbd62a1118c97", "d1ece25b7a48c074", "8aff0d58088fd4fc"),
    "LIVE_CODE": ("2975f83d2bfa082c", "eda81aa6c215455b", "cffec585444bc6b4", "39c64c3bfd381db9"),
    "OURS_CODE": ("e4d1537536e65eac", "41593ddd30269b2b", "5df05f4438784fbe", "7350bf0d084d046a"),
    "PRIOR_CODE": ("946e68ec3557d444", "84155773777e3e35", "f56923eec627fa80", "260bbb4df17162c5"),
}
# fingerprint -> the fingerprints of earlier code whose one-process training gives the same weights
SAME_TRAINING: dict[str, tuple[str, ...]] = {newest: tuple(older) for newest, *older in LINEAGE.values()}


def code_fingerprint(files: tuple[str, ...] = CODE) -> str:
    """A hash of the training code's syntax trees, docstrings and comments left out."""
    h = hashlib.sha256()
    for rel in files:
        tree = ast.parse((REPO_ROOT / "headpose_lib" / rel).read_text())
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and \
                    isinstance(getattr(body[0], "value", None), ast.Constant) and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
        h.update(ast.dump(tree).encode())
    return h.hexdigest()[:16]


def family_code(family: str) -> tuple[str, ...]:
    """The files whose code a family's models are trained by."""
    if family.startswith("causal_L"):
        return LIVE_CODE
    return {"sequence_cvae": OURS_CODE, "speech_prior": PRIOR_CODE}.get(family, CODE)


def same_training(recorded: str | None, current: str) -> bool:
    """Whether a model whose record carries `recorded` is what the code of fingerprint `current` trains."""
    return recorded == current or recorded in SAME_TRAINING.get(current, ())
