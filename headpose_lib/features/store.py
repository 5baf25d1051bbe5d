"""The corpus's audio features (section 3.3), computed once and cached under derived/features/.

For every session and actor, the 40 log filterbank values of each motion frame of the actor's whole channel
(`filterbank.log_filterbank`): audio frame k is motion frame k. One float32 .npy per channel, written
atomically. "We normalise all features to have unit variance and zero mean": the per-band mean and std are
fitted on the training split's speech only (the speaker's channel over each training utterance's span, from
`prepare.ensure_splits`), so nothing of the validation or test audio shapes them, and saved as
features/norm.json so prediction on new audio uses the same numbers.

manifest.json, written last, records the feature settings, each channel's audio file (size and mtime) and the
training split the normalisation was fitted on. `ensure_features` reuses every channel whose record still
matches and recomputes the rest; the normalisation is refitted whenever anything it depends on changed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from headpose_lib.core.atomic import save_npy, write_text
from headpose_lib.core.conventions import ACTORS, n_samples_for_frames
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import features_dir
from headpose_lib.core.progress import progress
from headpose_lib.corpus.load import Session, Utterance, load_corpus
from headpose_lib.features.filterbank import N_BANDS, FeatureNorm, feature_settings, log_filterbank

STORE_FORMAT = "headpose-feature-store"
STORE_VERSION = 1
MANIFEST = "manifest.json"
NORM = "norm.json"


def channel_name(session_id: str, actor: str) -> str:
    """The cache file name of one session channel, e.g. s000_A.npy."""
    return f"{session_id}_{actor}.npy"


def audio_record(session: Session, actor: str) -> dict:
    """What identifies a channel's audio and frames: file size, mtime and the session's frame count."""
    st = session.path("audio", actor).stat()
    return {"n_frames": session.n_frames, "audio_bytes": st.st_size, "audio_mtime_ns": st.st_mtime_ns}


def channel_features(session: Session, actor: str) -> np.ndarray:
    """Log filterbank of one actor's whole channel, one row per motion frame, float32 (n_frames, 40)."""
    x = session.audio(actor)  # (n_samples,) 16 kHz
    need = n_samples_for_frames(session.n_frames)
    if len(x) < need:  # the corpus format allows audio up to one frame short: the missing end is silence
        x = np.concatenate([x, np.zeros(need - len(x), np.float32)])
    return log_filterbank(x, n_frames=session.n_frames, source=session.path("audio", actor))  # (n_frames, 40)


def speech_frames(channel, utterances: Iterable[Utterance]) -> Iterator[np.ndarray]:
    """The speaker's features over each utterance's span, (n_frames, 40) each; channel(session, actor) -> array."""
    for u in utterances:
        yield channel(u.session, u.speaker)[u.start_frame:u.end_frame]


def split_hash(utterances: Iterable[Utterance]) -> str:
    """A short hash of utterance ids, speakers and spans: which speech a normalisation was fitted on."""
    h = hashlib.sha256()
    for u in utterances:
        h.update(f"{u.utt_id},{u.session},{u.speaker},{u.start_frame},{u.end_frame}\n".encode())
    return h.hexdigest()[:16]


@dataclass
class FeatureStore:
    """Cached features of a corpus and their training-split normalisation."""

    root: Path
    norm: FeatureNorm
    manifest: dict
    _cache: dict = field(default_factory=dict, repr=False)

    def path(self, session_id: str, actor: str) -> Path:
        """The .npy file of one session channel."""
        return self.root / channel_name(session_id, actor)

    def raw(self, session_id: str, actor: str) -> np.ndarray:
        """Un-normalised log filterbank of a whole channel, read-only memory map (n_frames, 40)."""
        key = (session_id, actor)
        if key not in self._cache:
            entry = self.manifest["channels"].get(f"{session_id}_{actor}")
            if entry is None:
                raise KeyError(f"no features for session {session_id!r}, actor {actor!r}")
            x = np.load(self.path(session_id, actor), mmap_mode="r")  # (n_frames, 40)
            if x.shape != (entry["n_frames"], N_BANDS):
                raise HeadposeError(self.path(session_id, actor), f"shape {x.shape}, expected {(entry['n_frames'], N_BANDS)}")
            self._cache[key] = x
        return self._cache[key]

    def session(self, session_id: str, actor: str, normalised: bool = True) -> np.ndarray:
        """Features of a whole channel, float32 (n_frames, 40), normalised by default."""
        x = self.raw(session_id, actor)  # (n_frames, 40)
        return self.norm.apply(x) if normalised else np.array(x)

    def utterance(self, utt: Utterance, normalised: bool = True) -> np.ndarray:
        """The speaker's features over the utterance's frames, float32 (utt.n_frames, 40)."""
        x = self.raw(utt.session, utt.speaker)[utt.start_frame:utt.end_frame]  # (n_frames, 40)
        return self.norm.apply(x) if normalised else np.array(x)

    @property
    def train_utterances(self) -> int:
        """How many training utterances the normalisation was fitted on."""
        return int(self.manifest["norm"]["n_utterances"])


def _read_manifest(root: Path) -> dict | None:
    """The manifest, or None if missing, unreadable or of another format."""
    try:
        doc = json.loads((root / MANIFEST).read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    ok = isinstance(doc, dict) and doc.get("format") == STORE_FORMAT and doc.get("version") == STORE_VERSION
    return doc if ok and doc.get("settings") == feature_settings() else None


def load_features(corpus_path=None) -> FeatureStore:
    """Open the cached features of a corpus as they are (ensure_features makes and checks them)."""
    root = features_dir(corpus_path)
    manifest = _read_manifest(root)
    if manifest is None:
        raise HeadposeError(root / MANIFEST, "no complete feature cache (run ensure_features())")
    return FeatureStore(root, FeatureNorm.load(root / NORM), manifest)


def ensure_features(corpus_path=None, split_seed: int = 0, force: bool = False) -> FeatureStore:
    """Features of every session channel and their training-split normalisation, computed only where stale."""
    from headpose_lib.corpus.prepare import ensure_splits
    train = ensure_splits(corpus_path, seed=split_seed).of("train")  # generates and prepares the corpus if needed
    corpus = load_corpus(corpus_path)
    root = features_dir(corpus.root)
    old = None if force else _read_manifest(root)
    channels = {f"{s.session_id}_{a}": (s, a, audio_record(s, a)) for s in corpus.sessions for a in ACTORS}
    stale = [key for key, (s, a, rec) in channels.items()
             if old is None or old["channels"].get(key) != rec or not (root / channel_name(s.session_id, a)).is_file()]
    norm_rec = {"split_seed": split_seed, "train_hash": split_hash(train), "n_utterances": len(train)}
    if old is not None and not stale and set(old["channels"]) == set(channels) and \
            {k: old["norm"].get(k) for k in norm_rec} == norm_rec and (root / NORM).is_file():
        return FeatureStore(root, FeatureNorm.load(root / NORM), old)
    root.mkdir(parents=True, exist_ok=True)
    (root / MANIFEST).unlink(missing_ok=True)  # the cache is incomplete until the new manifest is written
    for key in progress(stale, desc="log filterbank", unit="channel"):
        s, a, _ = channels[key]
        save_npy(root / channel_name(s.session_id, a), channel_features(s, a))  # (n_frames, 40) float32
    manifest = {"format": STORE_FORMAT, "version": STORE_VERSION, "settings": feature_settings(),
                "corpus": corpus.name, "channels": {k: rec for k, (_, _, rec) in channels.items()}, "norm": norm_rec}
    channel = lambda sid, a: np.load(root / channel_name(sid, a), mmap_mode="r")  # noqa: E731  (n_frames, 40)
    norm = FeatureNorm.fit(speech_frames(channel, train))  # training speech only
    norm.save(root / NORM)
    manifest["norm"]["n_frames"] = int(norm.n_frames)
    write_text(root / MANIFEST, json.dumps(manifest, indent=1) + "\n")  # last: marks the cache complete
    return FeatureStore(root, norm, manifest)
