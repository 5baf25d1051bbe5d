"""Real-time factor of our log filterbank (numpy + scipy.fft) and of librosa's melspectrogram, side by side.

librosa cannot place frames at the exact 59.94 fps instants, so it runs on the same audio with its closest
equivalent, an integer hop of 267 samples (the same number of FFTs, give or take 0.025%); its first call,
which compiles with numba unless the cache in librosa's __pycache__ is warm, is timed and reported apart.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.signal

from headpose_lib.features import filterbank as F


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; the default is 10 minutes of audio, 5 timed runs each."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--seconds", type=float, default=600.0, help="length of the test audio in seconds")
    p.add_argument("--repeats", type=int, default=5, help="timed runs of each; the median is reported")
    p.add_argument("--no-librosa", action="store_true", help="time only our implementation")
    p.add_argument("--seed", type=int, default=0, help="seed for the test audio")
    return p.parse_args(argv)


def librosa_log_mel(librosa, x: np.ndarray) -> np.ndarray:
    """librosa's log mel spectrogram with our settings on an integer hop of 267 samples, (n_frames, 40)."""
    window = scipy.signal.get_window("hamming", F.WIN_LENGTH, fftbins=False)  # (534,)
    s = librosa.feature.melspectrogram(y=x, sr=F.SAMPLE_RATE, n_fft=F.N_FFT, hop_length=F.HALF_WINDOW,
                                       win_length=F.WIN_LENGTH, window=window, center=False, power=2.0,
                                       n_mels=F.N_BANDS, htk=True, norm=None, fmin=F.FMIN, fmax=F.FMAX)  # (40, n)
    return np.log(np.maximum(s.T, F.LOG_FLOOR))  # (n_frames, 40)


def median_seconds(fn, x: np.ndarray, repeats: int) -> tuple[float, int]:
    """Median wall time of fn(x) over `repeats` runs, and the number of frames it returned."""
    times, n = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        n = len(fn(x))
        times.append(time.perf_counter() - start)
    return statistics.median(times), n


def main(argv=None) -> None:
    """Print the real-time factor (audio seconds per compute second) of each implementation."""
    args = parse_args(argv)
    rng = np.random.default_rng(args.seed)
    x = (0.1 * rng.standard_normal(int(args.seconds * F.SAMPLE_RATE))).astype(np.float32)  # (n,)
    print(f"audio: {args.seconds:.0f} s of noise at {F.SAMPLE_RATE} Hz; median of {args.repeats} runs")
    F.log_filterbank(x[:F.SAMPLE_RATE])  # warm the window and filterbank caches
    ours, n_ours = median_seconds(F.log_filterbank, x, args.repeats)
    print(f"headpose  log_filterbank  {ours:8.3f} s  {n_ours:8d} frames  {args.seconds / ours:8.0f}x real time"
          f"  (an hour: {3600 * ours / args.seconds:.2f} s)")
    if args.no_librosa:
        return
    start = time.perf_counter()
    import librosa  # noqa: PLC0415 - timed: importing it is part of its cost
    librosa_log_mel(librosa, x[:F.SAMPLE_RATE])
    print(f"librosa   import + first call  {time.perf_counter() - start:.2f} s (numba compile, or its cache)")
    theirs, n_theirs = median_seconds(lambda y: librosa_log_mel(librosa, y), x, args.repeats)
    print(f"librosa   melspectrogram  {theirs:8.3f} s  {n_theirs:8d} frames  {args.seconds / theirs:8.0f}x real time"
          f"  (an hour: {3600 * theirs / args.seconds:.2f} s)")
    print(f"ours is {theirs / ours:.1f}x faster than librosa")


if __name__ == "__main__":
    main()
