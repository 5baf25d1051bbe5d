"""The evaluation rows and scores: baselines that do what they say, metrics that reach their bounds."""

import numpy as np
import pytest

from headpose_lib.corpus import stats
from headpose_lib.corpus.load import Utterance
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits
from headpose_lib.evaluation import scoring as ev
from headpose_lib.features.store import ensure_features


def test_fit_length_cuts_and_tiles():
    x = np.arange(5)[:, None].repeat(3, 1)
    assert ev.fit_length(x, 3)[:, 0].tolist() == [0, 1, 2]
    assert ev.fit_length(x, 7)[:, 0].tolist() == [0, 1, 2, 3, 4, 0, 1]


@pytest.fixture(scope="module")
def tiny(tiny_corpus):
    prepared, store, split = ensure_prepared(tiny_corpus), ensure_features(tiny_corpus), ensure_splits(tiny_corpus)
    return prepared, store, split.of("train")


def test_baselines(tiny):
    prepared, store, train = tiny
    u = next(v for v in train if v.speaker == "A" and v.n_frames >= 64)
    feats, y = store.utterance(u), prepared.track(u, "speaker")
    nn = ev.nearest_neighbour_predictor(prepared, store, train)("speaker_A")(u, feats, y)
    assert nn.shape == (1, u.n_frames, 3)
    np.testing.assert_allclose(nn[0], y, atol=1e-5)  # its own audio is its nearest neighbour, window by window
    mean = ev.mean_pose_predictor(prepared, train)("speaker_A")(u, feats, y)
    pooled = np.concatenate([prepared.track(v, "speaker") for v in train if v.speaker == "A"])
    np.testing.assert_allclose(mean[0], np.broadcast_to(pooled.mean(0), y.shape), rtol=1e-5)
    clip = ev.random_clip_predictor(prepared, train, seed=1)("speaker_A")
    a, b = clip(u, feats, y), clip(u, feats, y)
    assert np.array_equal(a, b) and a.shape == (1, u.n_frames, 3)
    assert ev.copy_speaker_predictor()("speaker_A") is None
    np.testing.assert_array_equal(ev.copy_speaker_predictor()("listener_B")(u, feats, y)[0], y)


def _fake_test(rng, n=4, T=120, k=5):
    utts = {g: [Utterance(f"{g}{i}", "s0", "A" if g in ("speaker_A", "listener_B") else "B", 0, T)
                for i in range(n)] for g in stats.GROUPS}
    true = {g: [np.cumsum(rng.normal(0, 0.1, (T, 3)), 0) for _ in range(n)] for g in stats.GROUPS}
    alts = {g: [t[None] + rng.normal(0, 0.3, (k, T, 3)) for t in true[g]] for g in stats.GROUPS}
    feats = {u.utt_id: rng.normal(size=(T, 40)) for g in stats.GROUPS for u in utts[g]}
    return ev.TestSet(utts, true, true, feats, alts, np.ones(3))


def test_a_perfect_prediction_scores_at_the_bounds():
    rng = np.random.default_rng(0)
    test = _fake_test(rng)
    groups = ev.ROLE_GROUPS["speaker"]
    table = stats.table1({g: test.true[g] for g in groups})
    perfect = {g: [t[None] for t in test.true[g]] for g in groups}
    row = ev.score(perfect, test, ev.mse_floor(test, groups), table)
    assert row["MSE"] == 0 and row["FD pose"] < 1e-4 and row["H speed"] == 0 and row["stats |log|"] == 0
    still = {g: [np.zeros((1, *t.shape)) for t in test.true[g]] for g in groups}
    worse = ev.score(still, test, ev.mse_floor(test, groups), table)
    assert worse["MSE"] > 0 and worse["stats |log|"] == np.inf and worse["best CCC"] < row["best CCC"]
    two = {g: [np.stack([t, t + 0.3]) for t in test.true[g]] for g in groups}
    assert ev.score(two, test, None, table)["spread / true"] > 0 and row["spread / true"] == 0


def test_floor_is_zero_when_the_alternatives_agree_with_the_recording():
    rng = np.random.default_rng(1)
    test = _fake_test(rng)
    test.alternatives = {g: [np.repeat(t[None], 5, 0) for t in test.true[g]] for g in stats.GROUPS}
    assert ev.mse_floor(test, ev.ROLE_GROUPS["speaker"]) < 1e-20
    noisy = _fake_test(np.random.default_rng(1))  # 5 alternatives = the recording + N(0, 0.3^2) each
    # the recording is here the conditional mean itself: (rec - mean of 5)^2 is 0.09 / 5, times 5 / 6
    assert ev.mse_floor(noisy, ev.ROLE_GROUPS["speaker"]) == pytest.approx(0.09 / 6, rel=0.1)


def test_coupling_prefers_the_true_partner():
    rng = np.random.default_rng(2)
    test = _fake_test(rng, T=400)
    groups = ev.ROLE_GROUPS["listener"]
    from headpose_lib.evaluation import coupling
    follow = {g: [] for g in groups}
    for g in groups:  # a listener that nods 10 frames after each prosodic event of its speaker
        for u in test.utts[g]:
            e = coupling.prosodic_events(test.features[u.utt_id])
            nod = np.zeros((400, 3))
            nod[10:, 0] = e[:-10]
            follow[g].append(nod[None])
    mism = {g: [follow[g][(i + 1) % len(follow[g])] for i in range(len(follow[g]))] for g in groups}
    row = ev.score(follow, test, None, stats.table1({g: test.true[g] for g in groups}), mism)
    assert row["coupling"] > 0.9 and row["mismatched"] < 0.5


def test_winners_follow_each_metric_direction():
    rows = {"a": {"MSE": 1.0, "best CCC": 0.2, "spread / true": 0.5, "speed deg/s": 10.0},
            "b": {"MSE": 2.0, "best CCC": 0.4, "spread / true": 1.5, "speed deg/s": 30.0},
            "true alternative": {"MSE": 0.1, "speed deg/s": 25.0}}
    w = ev.winners(rows)
    assert w["MSE"] == "a" and w["best CCC"] == "b" and w["spread / true"] == "b" and w["speed deg/s"] == "b"
    assert "true alternative" not in w.values()
