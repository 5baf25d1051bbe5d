"""The generator's known truth: the yaw bob's side, and the draws with that side averaged out."""

from dataclasses import replace

import numpy as np

from headpose_lib.core.seeding import rng
from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.synthetic import motion, truth


def test_bob_phase_swaps_only_the_side_of_the_yaw_bob(tiny_corpus):
    corpus = load_corpus(tiny_corpus)
    sc, st = truth.script(corpus, corpus.sessions[0].session_id), truth.styles(corpus)[0]
    n = corpus.sessions[0].n_frames
    a, b = (motion.gesture_tracks(sc, 0, st, n, rng(5, "t"), bob_phase=p) for p in (0, 1))
    micro = np.asarray(st.micro_gain)
    micro[0, 1] = 0.0
    no_bob = motion.gesture_tracks(sc, 0, replace(st, micro_gain=tuple(map(tuple, micro.tolist()))), n, rng(5, "t"))
    assert np.array_equal(a.target, b.target) and np.array_equal(a.direct[:, [0, 2]], b.direct[:, [0, 2]])
    assert np.abs(a.direct[:, 1] - b.direct[:, 1]).max() > 0.5  # degrees: the bob is there, on the other side
    np.testing.assert_allclose(a.direct[:, 1] + b.direct[:, 1], 2 * no_bob.direct[:, 1], atol=1e-12)


def test_parity_blind_draws_average_the_bob_out(tiny_corpus):
    corpus, prepared = load_corpus(tiny_corpus), ensure_prepared(tiny_corpus)
    utts = ensure_splits(tiny_corpus).of("train", "speaker")[:3]
    alts = truth.alternatives_by_utterance(corpus, prepared, utts, "speaker", 2)
    blind = truth.parity_blind(corpus, prepared, utts, "speaker", 2)
    assert truth.parity_blind(corpus, prepared, utts, "speaker", 2, drawn=alts).keys() == blind.keys()
    for u in utts:
        a, b = alts[u.utt_id], blind[u.utt_id]  # (2, T, 3) normalised
        assert a.shape == b.shape
        yaw_step = lambda x: np.abs(np.diff(x[..., 1], axis=-1)).mean()  # noqa: E731  the bob is fast yaw motion
        assert yaw_step(b) < 0.8 * yaw_step(a)
        assert np.abs(a[..., 0] - b[..., 0]).max() < 0.1 * np.abs(a[..., 0]).max()  # the nod barely moves


def test_error_to_mean_takes_out_the_noise_of_the_mean():
    r = np.random.default_rng(0)
    truth_mean = r.standard_normal((400, 3))
    track = truth_mean + 2.0 * r.standard_normal((400, 3))  # a draw of another spread than the K draws
    draws = truth_mean + 0.5 * r.standard_normal((4, 400, 3))
    exact = ((truth_mean - track) ** 2).sum(0)
    raw = ((draws.mean(0) - track) ** 2).sum(0)
    est = truth.error_to_mean(track, draws)
    assert np.all(raw > est) and np.allclose(est, exact, rtol=0.05)
