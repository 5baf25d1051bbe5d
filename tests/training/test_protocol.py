"""The training protocol on tiny linear models and scripted validation losses (small for testing efficiency)."""

import math
import pickle
import random
from collections import namedtuple

import numpy as np
import pytest
import torch
from torch import nn

from headpose_lib.core.errors import HeadposeError
from headpose_lib.training.checkpoint import load_checkpoint, restore, save_checkpoint
from headpose_lib.training.protocol import TrainConfig, epoch_files, epoch_path, plot_history, to_device, train

MODEL_CONFIG = {"n_input": 4, "n_output": 2}


def tiny_model(seed=0):
    """A 4 -> 2 linear layer."""
    torch.manual_seed(seed)
    return nn.Linear(4, 2)


def mse(model, batch):
    """Mean squared error of a (x, y) batch."""
    x, y = batch
    return ((model(x) - y) ** 2).mean()


def regression(n_train=48, n_val=24, seed=0):
    """Noisy linear data, and batch callables: train batches of 8 shuffled by torch's global RNG each epoch."""
    g = torch.Generator().manual_seed(seed)
    w = torch.randn(4, 2, generator=g)
    x = torch.randn(n_train + n_val, 4, generator=g)
    y = x @ w + 0.5 * torch.randn(n_train + n_val, 2, generator=g)

    def train_batches():
        order = torch.randperm(n_train)  # drawn from the RNG that train() seeds and checkpoints
        return [(x[order[i:i + 8]], y[order[i:i + 8]]) for i in range(0, n_train, 8)]

    return train_batches, lambda: [(x[n_train:], y[n_train:])]


def scripted(values, tail):
    """Batches whose validation loss follows `values`, then stays at `tail`; training minimises a real MSE."""
    calls = []
    x, y = torch.randn(8, 4), torch.randn(8, 2)

    def val_batches():
        calls.append(None)
        v = values[len(calls) - 1] if len(calls) <= len(values) else tail
        return [{"x": x, "y": y, "val": torch.tensor(float(v))}]

    def loss_fn(model, batch):
        loss = ((model(batch["x"]) - batch["y"]) ** 2).mean()
        return loss if model.training else batch["val"]

    return loss_fn, (lambda: [{"x": x, "y": y}]), val_batches


def strip(history):
    """History without wall-clock times."""
    return [{k: v for k, v in r.items() if k != "seconds"} for r in history]


FAST = dict(lr=0.05, min_lr=5e-4, patience=2, seed=1)  # three phases that run out of patience in a few epochs


def run(folder, model=None, data=None, progress=False, **overrides):
    """train() on the regression problem with the FAST protocol."""
    model = model or tiny_model()
    train_b, val_b = data or regression()
    cfg = TrainConfig(**{**FAST, **overrides})
    return model, train(model, mse, train_b, val_b, folder, cfg, MODEL_CONFIG, extra={"mean": [0.0, 1.0]},
                        progress=progress)


def test_config_defaults_are_the_papers_and_unknown_keys_are_refused():
    cfg = TrainConfig()
    assert (cfg.lr, cfg.lr_factor, cfg.min_lr, cfg.patience, cfg.max_epochs) == (1e-3, 10.0, 1e-5, 5, None)
    assert np.allclose(cfg.lrs(), [1e-3, 1e-4, 1e-5])
    assert TrainConfig.from_dict({"patience": 3}).patience == 3
    with pytest.raises(HeadposeError, match="unknown TrainConfig keys"):
        TrainConfig.from_dict({"patiance": 3})
    with pytest.raises(HeadposeError):
        TrainConfig(min_lr=1e-2)


def test_paper_schedule_divides_lr_by_ten_down_to_1e5_then_stops(tmp_path):
    loss_fn, train_b, val_b = scripted([3, 2, 1], tail=1.5)  # validation stops improving after epoch 3
    res = train(tiny_model(), loss_fn, train_b, val_b, tmp_path, TrainConfig(), MODEL_CONFIG, progress=False)
    lrs = [r["lr"] for r in res.history]
    assert np.allclose(lrs, [1e-3] * 8 + [1e-4] * 5 + [1e-5] * 5)  # 3 improving + 5 patience, then 5 + 5
    assert [r["phase"] for r in res.history] == [0] * 8 + [1] * 5 + [2] * 5
    assert res.stopped == "protocol" and res.best_epoch == 3 and res.best_val_loss == 1.0


@pytest.fixture()
def optimizers(monkeypatch):
    """Every RMSprop that train() makes, in order, each logging (lr, alpha, state empty) at each of its steps."""
    made = []

    class Recording(torch.optim.RMSprop):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.steps = []
            made.append(self)

        def step(self, closure=None):
            group = self.param_groups[0]
            self.steps.append((group["lr"], group["alpha"], not self.state))
            return super().step(closure)

    monkeypatch.setattr(torch.optim, "RMSprop", Recording)
    return made


def test_the_optimizer_runs_each_phase_at_its_lr_with_a_fresh_rmsprop(tmp_path, optimizers):
    loss_fn, train_b, val_b = scripted([3, 2, 1], tail=1.5)  # a plateau after epoch 3: 8 + 5 + 5 epochs
    moves = []  # per epoch: |weights after its one training step - weights before|

    def tracking(model, batch):
        w = torch.cat([p.detach().flatten().clone() for p in model.parameters()])
        if model.training:
            moves.append(w)
        else:
            moves[-1] = (w - moves[-1]).abs()
        return loss_fn(model, batch)

    res = train(tiny_model(), tracking, train_b, val_b, tmp_path, TrainConfig(), MODEL_CONFIG, progress=False)
    assert len(res.history) == 18 and len(optimizers) == 3  # one optimizer per phase, none reused
    for opt, lr, n in zip(optimizers, [1e-3, 1e-4, 1e-5], [8, 5, 5]):
        assert [s[0] for s in opt.steps] == [lr] * n and {s[1] for s in opt.steps} == {0.9}
        assert [s[2] for s in opt.steps] == [True] + [False] * (n - 1)  # empty statistics at its first step only
    # The effect: RMSprop's first step from empty statistics moves every weight by lr / sqrt(1 - alpha).
    for epoch, lr in ((1, 1e-3), (9, 1e-4), (14, 1e-5)):
        torch.testing.assert_close(moves[epoch - 1], torch.full_like(moves[epoch - 1], lr / math.sqrt(0.1)),
                                   rtol=1e-3, atol=0)


def test_a_resumed_run_continues_the_phase_with_the_saved_optimizer(tmp_path, optimizers):
    loss_fn, train_b, val_b = scripted([3, 2, 1], tail=1.5)
    train(tiny_model(), loss_fn, train_b, val_b, tmp_path, TrainConfig(max_epochs=10), MODEL_CONFIG, progress=False)
    optimizers.clear()
    loss_fn, train_b, val_b = scripted([3, 2, 1], tail=1.5)
    train(tiny_model(), loss_fn, train_b, val_b, tmp_path, TrainConfig(max_epochs=15), MODEL_CONFIG, progress=False)
    assert [s[0] for s in optimizers[0].steps] == [1e-4] * 3 and not optimizers[0].steps[0][2]  # epochs 11-13
    assert [s[0] for s in optimizers[1].steps] == [1e-5] * 2 and optimizers[1].steps[0][2]  # epochs 14-15


@pytest.mark.parametrize("where", ["training", "validation"])
def test_a_nan_loss_stops_the_run_and_keeps_the_finished_epochs(tmp_path, where):
    loss_fn, train_b, val_b = scripted([3, 2, 1], tail=1.5)
    epochs = []  # finished epochs, from on_epoch

    def poisoned(model, batch):
        loss = loss_fn(model, batch)
        return loss * math.nan if len(epochs) == 2 and model.training == (where == "training") else loss

    with pytest.raises(HeadposeError, match=f"{where} loss is nan in epoch 3") as err:
        train(tiny_model(), poisoned, train_b, val_b, tmp_path, TrainConfig(prune=False), MODEL_CONFIG,
              progress=False, on_epoch=epochs.append)
    assert str(tmp_path) in str(err.value) and "\n" not in str(err.value)
    assert sorted(epoch_files(tmp_path)) == [1, 2] and not (tmp_path / "best.pt").exists()  # epoch 3 not saved


def test_patience_counts_epochs_since_the_last_strict_improvement(tmp_path):
    # epochs 4-7 stale, epoch 8 improves (resets the count), epochs 9-13 stale; a tie (0.5 at epoch 9) is no improvement
    loss_fn, train_b, val_b = scripted([3, 2, 1, 1.5, 1.5, 1.5, 1.5, 0.5, 0.5], tail=0.7)
    res = train(tiny_model(), loss_fn, train_b, val_b, tmp_path, TrainConfig(), MODEL_CONFIG, progress=False)
    assert [r["stale"] for r in res.history[:13]] == [0, 0, 0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 5]
    assert [r["phase"] for r in res.history].index(1) == 13  # epoch 14 is the first at lr 1e-4
    assert len(res.history) == 23 and res.best_epoch == 8


def test_best_epoch_is_reloaded_at_each_lr_drop_and_kept_at_the_end(tmp_path):
    loss_fn, train_b, val_b = scripted([3, 2, 1, 1.5, 1.2, 0.9, 2, 2, 2, 2, 0.8], tail=5)
    done, first_batch = [], {}  # epochs finished; weights at the first training batch of each epoch

    def snapshot_loss(model, batch):
        first_batch.setdefault(len(done) + 1, {k: v.detach().clone() for k, v in model.state_dict().items()})
        return loss_fn(model, batch)

    model, cfg = tiny_model(), TrainConfig(patience=4, prune=False)

    res = train(model, snapshot_loss, train_b, val_b, tmp_path, cfg, MODEL_CONFIG, progress=False, on_epoch=done.append)
    assert res.best_epoch == 11 and res.history[10]["phase"] == 1
    first_of_phase = [r["epoch"] for k, r in enumerate(res.history) if k and r["phase"] != res.history[k - 1]["phase"]]
    assert first_of_phase == [11, 16]
    best_at_drop = {11: 6, 16: 11}  # epoch 6 was the best when phase 1 began, epoch 11 when phase 2 did
    for start, best in best_at_drop.items():
        weights = load_checkpoint(epoch_path(tmp_path, best))["state_dict"]
        for k, v in weights.items():
            torch.testing.assert_close(first_batch[start][k], v, rtol=0, atol=0)
    final = load_checkpoint(tmp_path / "best.pt")
    assert final["epoch"] == 11 and len(final["history"]) == len(res.history) == 19
    for k, v in model.state_dict().items():
        torch.testing.assert_close(v, final["state_dict"][k], rtol=0, atol=0)
        torch.testing.assert_close(v, load_checkpoint(epoch_path(tmp_path, 11))["state_dict"][k], rtol=0, atol=0)


def test_a_checkpoint_every_epoch_and_pruning_keeps_last_and_best(tmp_path):
    _, res = run(tmp_path / "all", prune=False, max_epochs=6)
    assert sorted(epoch_files(tmp_path / "all")) == [1, 2, 3, 4, 5, 6]
    for e, p in epoch_files(tmp_path / "all").items():
        ck = load_checkpoint(p)
        assert ck["epoch"] == e and len(ck["history"]) == e and ck["extra"] == {"mean": [0.0, 1.0]}
        assert ck["model_class"] == "Linear" and ck["model_config"] == MODEL_CONFIG
        assert ck["val_loss"] == ck["history"][-1]["val_loss"]
        group = ck["optimizer"]["param_groups"][0]  # what the optimizer held, not the run's own record
        assert group["lr"] == ck["lr"] == TrainConfig(**FAST).lrs()[ck["training"]["phase"]]
        assert group["alpha"] == 0.9
    _, res = run(tmp_path / "pruned", max_epochs=6)
    assert sorted(epoch_files(tmp_path / "pruned")) == sorted({6, res.best_epoch})
    assert strip(res.history) == strip(load_checkpoint(tmp_path / "all" / "best.pt")["history"])


def test_max_epochs_caps_the_run(tmp_path):
    _, res = run(tmp_path, max_epochs=3, progress=True)  # the bar must not break a headless run
    assert len(res.history) == 3 and res.stopped == "max_epochs" and res.best_path.is_file()


@pytest.mark.parametrize("k", [1, 4, 9])
def test_resume_after_interruption_matches_an_uninterrupted_run(tmp_path, k):
    full_model, full = run(tmp_path / "full")
    assert full.stopped == "protocol" and len({r["phase"] for r in full.history}) == 3
    assert k < len(full.history)
    run(tmp_path / "cut", max_epochs=k)  # interrupted after epoch k ...
    random.random(), np.random.rand(), torch.rand(3)  # ... and some other randomness before the restart
    resumed_model, resumed = run(tmp_path / "cut", model=tiny_model(seed=99))
    assert resumed.resumed_from == k and resumed.best_epoch == full.best_epoch
    assert strip(resumed.history) == strip(full.history)
    for key, v in full_model.state_dict().items():
        torch.testing.assert_close(resumed_model.state_dict()[key], v, rtol=0, atol=0)


def test_resume_after_a_crash_inside_an_epoch(tmp_path):
    full_model, full = run(tmp_path / "full")
    train_b, val_b = regression()
    n = {"batches": 0}

    def crashing(model, batch):
        n["batches"] += 1
        if n["batches"] == 7 * 4 + 3:  # inside epoch 5 (7 loss calls per epoch: 6 train + 1 val batch)
            raise KeyboardInterrupt
        return mse(model, batch)

    with pytest.raises(KeyboardInterrupt):
        train(tiny_model(), crashing, train_b, val_b, tmp_path / "cut", TrainConfig(**FAST), MODEL_CONFIG,
              progress=False)
    assert max(epoch_files(tmp_path / "cut")) == 4
    model, res = run(tmp_path / "cut", model=tiny_model(seed=5))
    assert res.resumed_from == 4 and strip(res.history) == strip(full.history)
    for key, v in full_model.state_dict().items():
        torch.testing.assert_close(model.state_dict()[key], v, rtol=0, atol=0)


def test_a_finished_folder_returns_the_same_result_and_refuses_another_protocol(tmp_path):
    model, res = run(tmp_path)
    again_model, again = run(tmp_path, model=tiny_model(seed=3))
    assert again.resumed_from == len(res.history) and strip(again.history) == strip(res.history)
    torch.testing.assert_close(again_model.weight, model.weight, rtol=0, atol=0)
    with pytest.raises(HeadposeError, match="training config"):
        run(tmp_path, patience=3)
    with pytest.raises(HeadposeError, match="model_config"):
        train(tiny_model(), mse, *regression(), tmp_path, TrainConfig(**FAST), {"n_input": 5}, progress=False)


def test_seeded_runs_agree_and_other_seeds_differ(tmp_path):
    _, a = run(tmp_path / "a", max_epochs=4)
    _, b = run(tmp_path / "b", max_epochs=4)
    _, c = run(tmp_path / "c", max_epochs=4, seed=2)
    assert strip(a.history) == strip(b.history)
    assert [r["train_loss"] for r in a.history] != [r["train_loss"] for r in c.history]


def test_components_and_vectors_are_averaged_per_epoch(tmp_path):
    x = torch.randn(10, 4)

    def cvae_like(model, batch):
        recon = (model(batch) ** 2).mean()
        kl_per_dim = torch.stack([recon.detach() * 0 + 1.0, recon.detach() * 0 + 3.0])  # (n_latent,)
        return {"loss": recon + kl_per_dim.sum(), "recon": recon, "kl": kl_per_dim, "beta": 0.5}

    res = train(tiny_model(), cvae_like, lambda: [x[:4], x[4:]], lambda: [x], tmp_path,
                TrainConfig(max_epochs=2), MODEL_CONFIG, progress=False)
    rec = res.history[0]
    assert rec["train"]["kl"] == [1.0, 3.0] and rec["val"]["beta"] == 0.5
    assert math.isclose(rec["val_loss"], rec["val"]["recon"] + 4.0, rel_tol=1e-6)


def test_batches_may_take_the_epoch_for_a_seeded_shuffle(tmp_path):
    seen = []

    def train_batches(epoch):
        seen.append(epoch)
        return [(torch.randn(4, 4), torch.randn(4, 2))]

    train(tiny_model(), mse, train_batches, lambda: [(torch.randn(4, 4), torch.randn(4, 2))], tmp_path,
          TrainConfig(max_epochs=3), MODEL_CONFIG, progress=False)
    assert seen == [0, 1, 2]


def test_to_device_handles_tensors_tuples_lists_dicts():
    Pair = namedtuple("Pair", "x y")
    batch = {"a": (torch.ones(2), [torch.zeros(1)]), "b": Pair(torch.ones(1), "label"), "n": 3}
    out = to_device(batch, "cpu")
    assert isinstance(out["a"], tuple) and isinstance(out["a"][1], list) and isinstance(out["b"], Pair)
    assert out["b"].y == "label" and out["n"] == 3 and torch.equal(out["a"][0], torch.ones(2))


class Payload:
    """An arbitrary object, which a weights_only load must refuse."""


def test_load_refuses_what_is_not_a_headpose_checkpoint(tmp_path):
    good = tmp_path / "good.pt"
    save_checkpoint(good, tiny_model(), MODEL_CONFIG, extra={"std": np.array([1.0, 2.0]), "n": np.int64(3)})
    assert load_checkpoint(good)["extra"] == {"std": [1.0, 2.0], "n": 3}
    ck = load_checkpoint(good)
    cases = {"missing.pt": None, "corrupt.pt": b"\x80\x02garbage" + bytes(range(200)),
             "text.pt": b"epoch,loss\n1,0.5\n", "truncated.pt": good.read_bytes()[:100]}
    for name, content in cases.items():
        if content is not None:
            (tmp_path / name).write_bytes(content)
    torch.save([1, 2], tmp_path / "list.pt")
    torch.save({**ck, "format": "keras"}, tmp_path / "keras.pt")
    torch.save({**ck, "version": 2}, tmp_path / "v2.pt")
    torch.save({"format": "headpose-checkpoint", "version": 1}, tmp_path / "partial.pt")
    torch.save({**ck, "extra": {"obj": Payload()}}, tmp_path / "object.pt")
    with open(tmp_path / "pickled.pt", "wb") as f:
        pickle.dump({"format": "headpose-checkpoint", "version": 1, "x": Payload()}, f, protocol=2)
    problems = {"missing.pt": "does not exist", "corrupt.pt": "corrupt", "text.pt": "corrupt",
                "truncated.pt": "corrupt", "list.pt": "holds a list", "partial.pt": "lacks the keys",
                "keras.pt": "checkpoint format keras version 1, expected headpose-checkpoint version 1",
                "v2.pt": "checkpoint format headpose-checkpoint version 2, expected headpose-checkpoint version 1",
                "object.pt": "Payload object, which a weights_only load refuses",
                "pickled.pt": "Payload object, which a weights_only load refuses"}
    for name, problem in problems.items():
        with pytest.raises(HeadposeError, match=problem) as err:
            load_checkpoint(tmp_path / name)
        assert str(tmp_path / name) in str(err.value) and "\n" not in str(err.value)


def test_save_refuses_objects_a_weights_only_load_would_refuse(tmp_path):
    with pytest.raises(HeadposeError, match=r"extra\['obj'\] is a Payload"):
        save_checkpoint(tmp_path / "x.pt", tiny_model(), MODEL_CONFIG, extra={"obj": Payload()})
    assert not (tmp_path / "x.pt").exists() and list(tmp_path.iterdir()) == []


def test_restore_loads_weights_into_a_model_of_the_same_class(tmp_path):
    src = tiny_model(seed=1)
    save_checkpoint(tmp_path / "m.pt", src, MODEL_CONFIG)
    dst = tiny_model(seed=2)
    restore(dst, tmp_path / "m.pt")
    torch.testing.assert_close(dst.weight, src.weight)
    with pytest.raises(HeadposeError, match="not a Sequential"):
        restore(nn.Sequential(nn.Linear(4, 2)), tmp_path / "m.pt")


def test_plot_history(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    _, res = run(tmp_path)
    ax = plot_history(res.history)
    assert ax.get_yscale() == "log" and ax.get_xlabel() == "epoch" and "epoch" in ax.get_title()
    assert len(ax.lines) == 3 + 2  # train, validation, best star, two lr drops
