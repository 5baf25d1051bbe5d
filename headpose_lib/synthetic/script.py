"""The conversation script: who speaks when, and the prosodic events of every utterance.

The script is the generator's latent description of the speech. The audio is synthesised from it
(`speech.py`) and the head motion is drawn from it (`motion.py`), so conditioning on the script is
conditioning on the audio: re-drawing the motion with a new seed and the same script gives the true
alternatives for the same speech.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from headpose_lib.core.conventions import ACTORS, FPS


@dataclass(frozen=True)
class Voice:
    """An actor's voice: F0 range in Hz, formant scale and speaking rate."""

    f0_low: float      # bottom of the speaking range, Hz
    f0_high: float     # top of the speaking range, Hz
    formant_scale: float  # vocal tract length factor (1.0 = adult male)
    syllable_rate: float  # syllables per second at neutral arousal
    breathiness: float    # aspiration noise relative to voicing


VOICES = {
    "A": Voice(f0_low=180.0, f0_high=260.0, formant_scale=1.17, syllable_rate=4.6, breathiness=0.08),
    "B": Voice(f0_low=90.0, f0_high=140.0, formant_scale=1.0, syllable_rate=4.2, breathiness=0.05),
}


@dataclass
class Script:
    """Flat arrays of a session's events; times in seconds from the session start."""

    # utterances
    utt_speaker: np.ndarray   # (U,) int, 0 = A, 1 = B
    utt_start: np.ndarray     # (U,) first sample of speech
    utt_end: np.ndarray       # (U,)
    utt_arousal: np.ndarray   # (U,) in [0, 1]; high = emotive and emphatic
    # phrases (intonational phrases, separated by pauses)
    phr_utt: np.ndarray       # (P,) utterance index
    phr_start: np.ndarray     # (P,)
    phr_end: np.ndarray       # (P,)
    phr_rise: np.ndarray      # (P,) bool, phrase-final rise (question) instead of a fall
    # syllables
    syl_phr: np.ndarray       # (S,) phrase index
    syl_start: np.ndarray     # (S,) start of the syllable (consonant onset)
    syl_vowel: np.ndarray     # (S,) start of the vowel nucleus
    syl_end: np.ndarray       # (S,)
    syl_accent: np.ndarray    # (S,) pitch accent strength, 0 = unaccented, up to 1
    syl_vowel_id: np.ndarray  # (S,) index into speech.VOWELS
    syl_fricative: np.ndarray  # (S,) bool: the onset is a fricative (long noise) rather than a plosive burst
    duration: float = 0.0     # session length in seconds
    extra: dict = field(default_factory=dict)

    def to_npz_dict(self, prefix: str = "") -> dict:
        """The script as a flat dict of arrays for np.savez."""
        out = {f"{prefix}{k}": np.asarray(v) for k, v in self.__dict__.items() if k not in ("extra", "duration")}
        out[f"{prefix}duration"] = np.asarray(self.duration)
        return out

    @classmethod
    def from_npz(cls, data, prefix: str = "") -> "Script":
        """Rebuild a Script from `to_npz_dict` output."""
        names = [f for f in cls.__dataclass_fields__ if f not in ("extra", "duration")]
        kw = {n: np.asarray(data[f"{prefix}{n}"]) for n in names}
        return cls(**kw, duration=float(data[f"{prefix}duration"]))


def draw_utterance(rng: np.random.Generator, voice: Voice, t0: float, duration: float, arousal: float):
    """Phrases and syllables of one utterance starting at t0 and lasting about `duration` seconds."""
    phrases, syllables = [], []
    t, end = t0, t0 + duration
    rate = voice.syllable_rate * (0.9 + 0.25 * arousal)
    while end - t > 0.6:
        plen = min(rng.uniform(1.2, 3.2), end - t)
        if end - (t + plen) < 0.9:  # absorb a short remainder into this phrase
            plen = end - t
        p_end = t + plen
        rise = bool(rng.random() < 0.22)
        s = t
        syl = []
        while s < p_end - 0.12:
            d = rng.uniform(0.7, 1.3) / rate
            syl.append([s, d])
            s += d
        # pitch accents: roughly one per 3-4 syllables, more and stronger when aroused;
        # the phrase's nuclear accent falls on one of the last syllables
        n = len(syl)
        acc = np.zeros(n)
        p_acc = 0.2 + 0.2 * arousal
        hits = rng.random(n) < p_acc
        acc[hits] = rng.uniform(0.3, 0.8, hits.sum()) * (0.6 + 0.6 * arousal)
        if n >= 3:
            nuc = n - 1 - int(rng.integers(1, min(3, n - 1) + 1))
            acc[nuc] = max(acc[nuc], rng.uniform(0.5, 1.0) * (0.6 + 0.6 * arousal))
        acc = np.clip(acc, 0.0, 1.0)
        # accented syllables are longer: stretch them and shift the rest
        shift = 0.0
        for i, (s0, d) in enumerate(syl):
            d2 = d * (1.0 + 0.35 * acc[i])
            syl[i] = [s0 + shift, d2]
            shift += d2 - d
        p_end = syl[-1][0] + syl[-1][1] if syl else p_end
        phrases.append([t, p_end, rise])
        for i, (s0, d) in enumerate(syl):
            cons = rng.uniform(0.18, 0.38) * d
            syllables.append([len(phrases) - 1, s0, s0 + cons, s0 + d, acc[i], int(rng.integers(0, 7)),
                              bool(rng.random() < 0.45)])
        t = p_end + rng.uniform(0.15, 0.45)  # pause between phrases
    return phrases, syllables


def draw_session(rng: np.random.Generator, n_utterances: int, first_speaker: int = 0) -> Script:
    """A conversation of alternating utterances (2-10 s) with gaps and occasional overlaps."""
    utt, phr, syl = [], [], []
    t = rng.uniform(0.8, 1.5)
    speaker = first_speaker
    for u in range(n_utterances):
        if u > 0:
            speaker = 1 - speaker if rng.random() < 0.9 else speaker
        duration = rng.uniform(2.0, 10.0)
        arousal = float(np.clip(rng.beta(2.0, 2.5), 0.0, 1.0))
        voice = VOICES[ACTORS[speaker]]
        phrases, syllables = draw_utterance(rng, voice, t, duration, arousal)
        p0 = len(phr)
        for p in phrases:
            phr.append([u, p[0], p[1], p[2]])
        for s in syllables:
            syl.append([s[0] + p0] + s[1:])
        u_end = phrases[-1][1]
        utt.append([speaker, t, u_end, arousal])
        # next start: a gap, or an overlap when the other actor comes in early
        if rng.random() < 0.12 and u + 1 < n_utterances:
            t = u_end - rng.uniform(0.15, 0.5)
        else:
            t = u_end + rng.uniform(0.3, 1.4)
    duration = utt[-1][2] + rng.uniform(1.0, 1.8)
    U, P, S = np.array(utt, dtype=object), np.array(phr, dtype=object), np.array(syl, dtype=object)
    return Script(
        utt_speaker=U[:, 0].astype(np.int64), utt_start=U[:, 1].astype(np.float64),
        utt_end=U[:, 2].astype(np.float64), utt_arousal=U[:, 3].astype(np.float64),
        phr_utt=P[:, 0].astype(np.int64), phr_start=P[:, 1].astype(np.float64),
        phr_end=P[:, 2].astype(np.float64), phr_rise=P[:, 3].astype(bool),
        syl_phr=S[:, 0].astype(np.int64), syl_start=S[:, 1].astype(np.float64),
        syl_vowel=S[:, 2].astype(np.float64), syl_end=S[:, 3].astype(np.float64),
        syl_accent=S[:, 4].astype(np.float64), syl_vowel_id=S[:, 5].astype(np.int64),
        syl_fricative=S[:, 6].astype(bool), duration=float(duration),
    )


def n_frames_for_duration(duration: float) -> int:
    """Number of motion frames covering `duration` seconds."""
    return int(np.floor(duration * FPS))


def backchannel_cues(script: Script, speaker: int, min_speech: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Listener cue times (Ward and Tsukahara): a phrase-final fall into a pause, after enough speech.

    Returns (cue time in seconds, utterance index) for utterances spoken by `speaker`.
    """
    times, utts = [], []
    for u in np.flatnonzero(script.utt_speaker == speaker):
        last = script.utt_start[u]
        for p in np.flatnonzero(script.phr_utt == u):
            end = script.phr_end[p]
            if not script.phr_rise[p] and end - last >= min_speech:
                times.append(end)
                utts.append(u)
                last = end
    return np.asarray(times, dtype=np.float64), np.asarray(utts, dtype=np.int64)
