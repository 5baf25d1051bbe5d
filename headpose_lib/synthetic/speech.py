"""Procedural source-filter speech: a glottal source with an F0 contour, shaped by formant resonators.

Each syllable is an unvoiced onset (a fricative or a plosive burst) followed by a voiced vowel. The F0 contour
has declination over each phrase, a bump at every pitch accent and a phrase-final fall or rise; accented
syllables are longer and louder, and an utterance's arousal widens the F0 range and raises the level.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter, sosfilt

from headpose_lib.core.conventions import ACTORS, SAMPLE_RATE
from headpose_lib.synthetic.script import VOICES, Script, Voice

# Adult male formants F1, F2, F3 in Hz (Peterson and Barney style); a voice scales them.
VOWELS = np.array([
    [730, 1090, 2440],  # a
    [270, 2290, 3010],  # i
    [300, 870, 2240],   # u
    [530, 1840, 2480],  # e
    [570, 840, 2410],   # o
    [660, 1720, 2410],  # ae
    [490, 1350, 1690],  # er
], dtype=np.float64)
BANDWIDTHS = np.array([80.0, 110.0, 160.0, 250.0])
F4 = 3400.0


def f0_contour(script: Script, utt_mask: np.ndarray, voice: Voice, t: np.ndarray) -> np.ndarray:
    """F0 in Hz at times t (seconds) for the utterances selected by `utt_mask`; 0 outside phrases."""
    f0 = np.zeros_like(t)
    span = voice.f0_high - voice.f0_low
    for p in np.flatnonzero(utt_mask[script.phr_utt]):
        a = script.utt_arousal[script.phr_utt[p]]
        t0, t1 = script.phr_start[p], script.phr_end[p]
        i0, i1 = np.searchsorted(t, [t0, t1])
        tt = t[i0:i1]
        x = (tt - t0) / max(t1 - t0, 1e-3)
        # declination: from 60% of the range down to 25% across the phrase
        base = voice.f0_low + span * (0.6 - 0.35 * x)
        syl = np.flatnonzero(script.syl_phr == p)
        for s in syl[script.syl_accent[syl] > 0]:
            centre = 0.5 * (script.syl_vowel[s] + script.syl_end[s])
            width = 0.45 * (script.syl_end[s] - script.syl_start[s])
            height = span * script.syl_accent[s] * (0.5 + 0.9 * a)  # emotive speech: wider F0 range
            base = base + height * np.exp(-0.5 * ((tt - centre) / width) ** 2)
        # phrase-final movement over the last 250 ms: a fall to the floor, or a question rise
        tail = np.clip((tt - (t1 - 0.25)) / 0.25, 0.0, 1.0)
        final = span * (0.7 + 0.5 * a) * tail ** 2
        base = base + final if script.phr_rise[p] else base - 0.8 * final
        f0[i0:i1] = np.maximum(base, 0.6 * voice.f0_low)
    return f0


def _resonator(freq: float, bw: float, sr: int) -> np.ndarray:
    """Two-pole resonator with unit gain at DC, as one second-order section [b0, b1, b2, 1, a1, a2]."""
    r = np.exp(-np.pi * bw / sr)
    a = np.array([1.0, -2.0 * r * np.cos(2 * np.pi * freq / sr), r * r])
    return np.r_[a.sum(), 0.0, 0.0, a]


def _vocal_tract(formants: np.ndarray, sr: int) -> np.ndarray:
    """Cascade of four formant resonators as second-order sections, shape (4, 6)."""
    return np.stack([_resonator(f, bw, sr) for f, bw in zip(formants, BANDWIDTHS)])


def synthesize_channel(script: Script, actor: int, n_samples: int, rng: np.random.Generator,
                       sr: int = SAMPLE_RATE) -> np.ndarray:
    """The utterances of `actor` (0 = A, 1 = B) as one continuous channel of float samples."""
    voice = VOICES[ACTORS[actor]]
    t = np.arange(n_samples) / sr
    utt_mask = script.utt_speaker == actor
    f0 = f0_contour(script, utt_mask, voice, t)
    # glottal source: a sawtooth from the accumulated phase, tilted by a one-pole low-pass
    phase = np.cumsum(f0 / sr)
    saw = 2.0 * (phase - np.floor(phase)) - 1.0
    glottal = lfilter([1.0], [1.0, -0.9], np.diff(saw, prepend=0.0) * -1.0)
    noise = rng.standard_normal(n_samples)
    onset_env = np.zeros(n_samples)
    fric_env = np.zeros(n_samples)
    sel = np.flatnonzero(utt_mask[script.phr_utt[script.syl_phr]])
    vowel = np.zeros(n_samples)
    tail = int(0.03 * sr)  # let each vowel's resonances ring out
    for s in sel:
        a = script.utt_arousal[script.phr_utt[script.syl_phr[s]]]
        i0, iv, i1 = (int(round(x * sr)) for x in (script.syl_start[s], script.syl_vowel[s], script.syl_end[s]))
        i1 = min(i1, n_samples)
        if i1 - iv < 8:
            continue
        level = (0.5 + 0.6 * a) * (1.0 + 0.9 * script.syl_accent[s])  # accents and arousal are louder
        n = i1 - iv
        ramp = np.minimum(1.0, np.arange(n) / (0.02 * sr)) * np.minimum(1.0, (n - np.arange(n)) / (0.04 * sr))
        src = (glottal[iv:i1] + voice.breathiness * noise[iv:i1]) * level * ramp * (f0[iv:i1] > 0)
        j1 = min(i1 + tail, n_samples)
        tract = _vocal_tract(np.r_[VOWELS[script.syl_vowel_id[s]], F4] * voice.formant_scale, sr)
        vowel[iv:j1] += sosfilt(tract, np.r_[src, np.zeros(j1 - i1)])  # source-filter: vowel = tract * source
        env = fric_env if script.syl_fricative[s] else onset_env
        m = iv - i0
        if m > 4:
            shape = np.sin(np.pi * np.arange(m) / m) if script.syl_fricative[s] else np.exp(-np.arange(m) / (0.012 * sr))
            env[i0:iv] = np.maximum(env[i0:iv], 0.35 * level * shape)
    # unvoiced onsets: high-passed noise for fricatives, a broadband burst for plosives
    hiss = lfilter([1.0, -1.0], [1.0, -0.3], noise)
    onsets = hiss * fric_env + noise * onset_env * 0.6
    voiced = vowel != 0
    scale = np.percentile(np.abs(vowel[voiced]), 99.5) if voiced.any() else 1.0
    return 0.3 * vowel / max(scale, 1e-9) + 0.05 * onsets  # voiced peaks near 0.3 of full scale


def backchannel_hums(times: np.ndarray, actor: int, n_samples: int, rng: np.random.Generator,
                     sr: int = SAMPLE_RATE) -> np.ndarray:
    """Short nasal 'mm-hm' vocalisations of a listener at the given times (seconds)."""
    voice = VOICES[ACTORS[actor]]
    out = np.zeros(n_samples)
    nasal = np.stack([_resonator(280.0 * voice.formant_scale, 90.0, sr), _resonator(1100.0 * voice.formant_scale, 200.0, sr)])
    for t0 in times:
        n = int(rng.uniform(0.2, 0.4) * sr)
        i0 = int(t0 * sr)
        if i0 + n > n_samples:
            continue
        tt = np.arange(n) / sr
        f0 = voice.f0_low * (1.05 - 0.15 * tt / tt[-1])
        phase = np.cumsum(f0 / sr)
        src = 2.0 * (phase - np.floor(phase)) - 1.0
        env = np.sin(np.pi * np.arange(n) / n) ** 2
        hum = sosfilt(nasal, src) * env
        out[i0:i0 + n] += 0.08 * hum / max(np.abs(hum).max(), 1e-9)
    return out


def room_noise(n_samples: int, rng: np.random.Generator, level: float = 0.002) -> np.ndarray:
    """Low-level room noise with a pinkish (low-passed) spectrum."""
    return level * lfilter([1.0], [1.0, -0.95], rng.standard_normal(n_samples)) * 0.3
