"""Turn detection from the audio (`corpus.turns`, `headpose corpus import` without --utterances) against the truth.

The synthetic corpus's utterances.csv says who speaks when; the detector sees only the two audio channels.
Reported, over every session of the corpus:

- frame agreement: the share of motion frames where the detector and the truth agree on who is speaking
  (nobody, A, B or both); the goal is at least 90%;
- the same over the frames where somebody speaks;
- utterances found: true utterances with a detected turn of the same speaker over at least half of their frames
  (most should be found);
- turns matched: detected turns with at least half of their frames inside true utterances of their speaker.

    .venv/bin/python bench/bench_turns.py                      # the quick corpus, default settings
    .venv/bin/python bench/bench_turns.py --overlap keep --gap-s 0.4
"""

from __future__ import annotations

import argparse

import numpy as np

from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.turns import VadConfig, detect_turns

LABELS = ("nobody", "A", "B", "both")


def labels(spans, n_frames: int) -> np.ndarray:
    """Who speaks at each frame (n_frames,): 0 nobody, 1 A, 2 B, 3 both, from (actor, start, end) spans."""
    out = np.zeros(n_frames, np.int8)
    for actor, s, e in spans:
        out[s:e] |= 1 if actor == "A" else 2
    return out


def covered(spans, actor: str, n_frames: int) -> np.ndarray:
    """Frames (n_frames,) bool inside some span of the actor."""
    out = np.zeros(n_frames, bool)
    for a, s, e in spans:
        if a == actor:
            out[s:e] = True
    return out


def main(argv=None) -> None:
    """Detect turns in every session and print the agreement with the corpus's utterances."""
    d = VadConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--corpus", default=None, help="a synthetic corpus (default: $HEADPOSE_CORPUS or data/synthetic)")
    p.add_argument("--on-db", type=float, default=d.on_db)
    p.add_argument("--off-db", type=float, default=d.off_db)
    p.add_argument("--gap-s", type=float, default=d.gap_s)
    p.add_argument("--min-turn-s", type=float, default=d.min_turn_s)
    p.add_argument("--overlap", default=d.overlap, choices=("louder", "keep"))
    a = p.parse_args(argv)
    cfg = VadConfig(a.on_db, a.off_db, a.gap_s, a.min_turn_s, a.overlap)
    corpus = load_corpus(a.corpus)
    agree = speech_agree = n = n_speech = found = n_true = matched = n_det = 0
    confusion = np.zeros((4, 4), np.int64)  # true label x detected label, frames
    for s in corpus.sessions:
        true = [(u.speaker, u.start_frame, u.end_frame) for u in s.utterances]
        det, _ = detect_turns({x: s.audio(x) for x in "AB"}, s.n_frames, cfg)
        lt, ld = labels(true, s.n_frames), labels(det, s.n_frames)
        np.add.at(confusion, (lt, ld), 1)
        agree += int((lt == ld).sum())
        n += s.n_frames
        speech = lt > 0
        speech_agree += int((lt[speech] == ld[speech]).sum())
        n_speech += int(speech.sum())
        cover_det = {x: covered(det, x, s.n_frames) for x in "AB"}
        cover_true = {x: covered(true, x, s.n_frames) for x in "AB"}
        found += sum(cover_det[x][st:e].mean() >= 0.5 for x, st, e in true)
        matched += sum(cover_true[x][st:e].mean() >= 0.5 for x, st, e in det)
        n_true, n_det = n_true + len(true), n_det + len(det)
    print(f"corpus {corpus.name}: {len(corpus.sessions)} sessions, {n} frames ({n * 1001 / 60000 / 60:.1f} min)")
    print(f"settings: {cfg.record()}")
    print(f"frame agreement on who is speaking: {agree / n:.1%} (goal >= 90%)")
    print(f"  over the frames where somebody speaks: {speech_agree / max(n_speech, 1):.1%}")
    print(f"true utterances found: {found} of {n_true} ({found / max(n_true, 1):.1%})")
    print(f"detected turns matching a true utterance: {matched} of {n_det} ({matched / max(n_det, 1):.1%})")
    print("frames, true (rows) against detected (columns): " + ", ".join(LABELS))
    for i, name in enumerate(LABELS):
        print(f"  {name:>6}: " + " ".join(f"{v:7d}" for v in confusion[i]))


if __name__ == "__main__":
    main()
