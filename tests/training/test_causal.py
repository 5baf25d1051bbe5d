"""The causal family in the checkpoint cache and `headpose train causal`."""

from headpose_lib.app.cli import main
from headpose_lib.models.causal import CausalConfig
from headpose_lib.models.windows import WindowConfig
from headpose_lib.training import cache, protocol
from headpose_lib.training.causal import ensure_causal


def test_ensure_causal_trains_once_and_records_its_lookahead(tiny_corpus, monkeypatch):
    trained = []
    monkeypatch.setattr(cache, "train", lambda *a, **k: trained.append(1) or protocol.train(*a, **k))
    w, m = WindowConfig(n_steps=32, span_k=1, hop=16), CausalConfig(n_hidden=8, n_layers=1, lookahead=3)
    tcfg = protocol.TrainConfig(max_epochs=2, patience=1)
    model, ckpt = ensure_causal(tiny_corpus, "speaker_AB", w, m, tcfg, 16, progress=False)
    assert len(trained) == 1 and len(ckpt["history"]) == 2
    assert ckpt["extra"]["lookahead"] == 3 and ckpt["extra"]["role"] == "speaker" and ckpt["extra"]["burn_in"] == 8
    again, _ = ensure_causal(tiny_corpus, "speaker_AB", w, m, tcfg, 16, progress=False)
    assert len(trained) == 1  # loaded from its run folder
    other, _ = ensure_causal(tiny_corpus, "speaker_AB", w, CausalConfig(n_hidden=8, n_layers=1, lookahead=0), tcfg, 16,
                             progress=False)
    assert len(trained) == 2  # another look-ahead is another run


def test_train_causal_from_the_command_line(tiny_corpus, capsys):
    argv = ["train", "causal", "speaker_A", "--corpus", str(tiny_corpus), "--n-steps", "32", "--hop", "16",
            "--hidden", "8", "--layers", "1", "--max-epochs", "1", "--lookahead", "0"]
    assert main(argv) == 0 and "causal speaker_A: 1 epochs" in capsys.readouterr().out
    assert main(["train", "blstm", "speaker_A", "--corpus", str(tiny_corpus), "--lookahead", "3"]) == 2
    assert "--lookahead is for the causal family" in capsys.readouterr().err
