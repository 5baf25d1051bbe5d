"""ScratchLSTM against torch.nn.LSTM with copied weights, and the cell equations (1)-(6) one at a time."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

from headpose_lib.models.lstm import LSTMCell, LSTMLayer, ScratchLSTM, copy_from_torch, copy_to_torch, torch_state_dict

N_INPUT, N_HIDDEN, BATCH, TIME = 5, 4, 3, 7  # small for testing efficiency
TOL = {torch.float32: 1e-5, torch.float64: 1e-10}
UNEVEN = [7, 3, 5]  # one full-length sequence, two shorter ones, unsorted


def _pair(n_layers, bidirectional, dtype, seed=0):
    """A torch.nn.LSTM and a ScratchLSTM holding the same weights."""
    torch.manual_seed(seed)
    ref = nn.LSTM(N_INPUT, N_HIDDEN, n_layers, batch_first=True, bidirectional=bidirectional).to(dtype)
    ours = ScratchLSTM(N_INPUT, N_HIDDEN, n_layers, bidirectional).to(dtype)
    copy_from_torch(ours, ref)
    return ref, ours


def _run_torch(ref, x, lengths, state=None):
    """torch.nn.LSTM on a padded batch, through pack_padded_sequence when lengths are given."""
    if lengths is None:
        return ref(x, state)
    packed = pack_padded_sequence(x, torch.tensor(lengths), batch_first=True, enforce_sorted=False)
    out, (h_n, c_n) = ref(packed, state)
    out, _ = pad_packed_sequence(out, batch_first=True, total_length=x.shape[1])  # (batch, time, n_dir * H)
    return out, (h_n, c_n)


def _max_diffs(ref, ours, dtype, lengths, state=None, seed=1):
    """Largest |ours - torch| over outputs, h_n, c_n, and the gradients w.r.t. x, h_0, c_0 and every weight."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(BATCH, TIME, N_INPUT, generator=g, dtype=dtype)  # (batch, time, n_input)
    w_out = torch.randn(BATCH, TIME, ours.n_dir * N_HIDDEN, generator=g, dtype=dtype)  # random loss weights
    w_h = torch.randn(ours.n_layers * ours.n_dir, BATCH, N_HIDDEN, generator=g, dtype=dtype)
    w_c = torch.randn_like(w_h)
    results = []
    for model, run in ((ref, _run_torch), (ours, lambda m, x_, n, s: m(x_, n, s))):
        model.zero_grad()
        x_ = x.clone().requires_grad_()
        s = None if state is None else tuple(t.clone().requires_grad_() for t in state)
        out, (h_n, c_n) = run(model, x_, lengths, s)
        loss = (out * w_out).sum() + (h_n * w_h).sum() + (c_n * w_c).sum()
        loss.backward()
        grads = {f"grad {k}": v for k, v in
                 (torch_state_dict(model, grad=True) if model is ours else
                  {k: p.grad for k, p in model.named_parameters()}).items()}
        if s is not None:
            grads.update({"grad h_0": s[0].grad, "grad c_0": s[1].grad})
        results.append({"output": out.detach(), "h_n": h_n.detach(), "c_n": c_n.detach(), "grad x": x_.grad, **grads})
    theirs, mine = results
    assert theirs.keys() == mine.keys()
    return {k: (mine[k] - theirs[k]).abs().max().item() for k in theirs}


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("lengths", [None, UNEVEN], ids=["full", "uneven"])
@pytest.mark.parametrize("bidirectional", [False, True], ids=["uni", "bi"])
@pytest.mark.parametrize("n_layers", [1, 2])
def test_agrees_with_torch(n_layers, bidirectional, lengths, dtype):
    """Outputs, final states and all gradients match torch.nn.LSTM to 1e-5 (float32) / 1e-10 (float64)."""
    ref, ours = _pair(n_layers, bidirectional, dtype)
    diffs = _max_diffs(ref, ours, dtype, lengths)
    assert len(diffs) == 4 + 4 * n_layers * (2 if bidirectional else 1)  # output, h_n, c_n, x, 4 per cell
    bad = {k: v for k, v in diffs.items() if not v <= TOL[dtype]}
    assert not bad, bad


@pytest.mark.parametrize("lengths", [None, UNEVEN], ids=["full", "uneven"])
def test_agrees_with_torch_given_initial_state(lengths):
    """A given (h_0, c_0) is used, and its gradient matches, in a deep BLSTM."""
    ref, ours = _pair(2, True, torch.float64)
    g = torch.Generator().manual_seed(2)
    state = tuple(torch.randn(4, BATCH, N_HIDDEN, generator=g, dtype=torch.float64) for _ in range(2))
    diffs = _max_diffs(ref, ours, torch.float64, lengths, state)
    assert max(diffs.values()) <= TOL[torch.float64], diffs


def test_swapped_gates_disagree():
    """Negative control: copying torch's i and f blocks into the wrong gates makes outputs differ by a lot."""
    ref, ours = _pair(2, True, torch.float64)
    assert _max_diffs(ref, ours, torch.float64, UNEVEN)["output"] <= 1e-10
    copy_from_torch(ours, ref, gate_order=("f", "i", "c", "o"))
    diffs = _max_diffs(ref, ours, torch.float64, UNEVEN)
    assert diffs["output"] > 1e-2 and diffs["c_n"] > 1e-2 and diffs["grad x"] > 1e-2, diffs


def test_copy_round_trip():
    """copy_to_torch then copy_from_torch gives back the same parameters, and the torch copy computes the same."""
    torch.manual_seed(3)
    ours = ScratchLSTM(N_INPUT, N_HIDDEN, 2, True).double()
    ref = nn.LSTM(N_INPUT, N_HIDDEN, 2, batch_first=True, bidirectional=True).double()
    copy_to_torch(ours, ref)
    assert _max_diffs(ref, ours, torch.float64, UNEVEN)["output"] <= 1e-10
    again = ScratchLSTM(N_INPUT, N_HIDDEN, 2, True).double()
    copy_from_torch(again, ref)
    for (name, p), q in zip(ours.named_parameters(), again.parameters()):
        torch.testing.assert_close(p, q, rtol=0, atol=1e-15, msg=name)
    with pytest.raises(ValueError):
        copy_from_torch(ScratchLSTM(N_INPUT, N_HIDDEN, 1, True), ref)


def test_cell_matches_torch_lstm_cell():
    """One LSTMCell step equals torch.nn.LSTMCell's with copied weights."""
    torch.manual_seed(4)
    ref, cell = nn.LSTMCell(N_INPUT, N_HIDDEN).double(), LSTMCell(N_INPUT, N_HIDDEN).double()
    copy_from_torch(cell, ref)
    x, h, c = (torch.randn(BATCH, n, dtype=torch.float64) for n in (N_INPUT, N_HIDDEN, N_HIDDEN))
    for ours, theirs in zip(cell(x, (h, c)), ref(x, (h, c))):
        torch.testing.assert_close(ours, theirs, rtol=0, atol=1e-12)


def _cell_with(gate, bias, dtype=torch.float64):
    """A random cell whose gate ignores x and h and sits at sigmoid(bias) (or tanh(bias) for "c")."""
    torch.manual_seed(5)
    cell = LSTMCell(N_INPUT, N_HIDDEN).to(dtype)
    with torch.no_grad():
        getattr(cell, f"W_{gate}").zero_()
        getattr(cell, f"U_{gate}").zero_()
        getattr(cell, f"b_{gate}").fill_(bias)
    return cell


def test_forget_one_input_zero_keeps_memory():
    """f_t = 1 and i_t = 0 make C_t = C_{t-1} (eq. 4), step after step, whatever x_t is."""
    cell = _cell_with("f", 100.0)
    with torch.no_grad():
        cell.W_i.zero_(), cell.U_i.zero_(), cell.b_i.fill_(-100.0)
    c_0 = torch.randn(BATCH, N_HIDDEN, dtype=torch.float64)
    h, c = torch.zeros_like(c_0), c_0
    for _ in range(5):
        (h, c), gates = cell(torch.randn(BATCH, N_INPUT, dtype=torch.float64) * 10, (h, c), return_gates=True)
        assert torch.all(gates.f == 1) and torch.all(gates.i < 1e-40)
    torch.testing.assert_close(c, c_0, rtol=0, atol=1e-30)


def test_forget_zero_input_one_replaces_memory():
    """f_t = 0 and i_t = 1 make C_t = C~_t (eqs. 2, 4): the old memory is forgotten."""
    cell = _cell_with("f", -100.0)
    with torch.no_grad():
        cell.W_i.zero_(), cell.U_i.zero_(), cell.b_i.fill_(100.0)
    x, h = torch.randn(BATCH, N_INPUT, dtype=torch.float64), torch.randn(BATCH, N_HIDDEN, dtype=torch.float64)
    (_, c), gates = cell(x, (h, torch.randn_like(h) * 100), return_gates=True)
    c_tilde = torch.tanh(x @ cell.W_c.T + h @ cell.U_c.T + cell.b_c)  # eq. 2 by hand
    torch.testing.assert_close(c, c_tilde, rtol=0, atol=1e-12)
    torch.testing.assert_close(gates.c_tilde, c_tilde, rtol=0, atol=1e-15)


def test_output_gate_and_gate_ranges():
    """h_t = o_t * tanh(C_t) (eq. 6); o_t = 0 shuts h_t; sigmoid gates lie in (0, 1) and C~_t in (-1, 1)."""
    torch.manual_seed(6)
    cell = LSTMCell(N_INPUT, N_HIDDEN).double()
    x, h, c = (torch.randn(BATCH, n, dtype=torch.float64) for n in (N_INPUT, N_HIDDEN, N_HIDDEN))
    (h_1, c_1), gates = cell(x, (h, c), return_gates=True)
    torch.testing.assert_close(h_1, gates.o * torch.tanh(c_1), rtol=0, atol=1e-15)
    torch.testing.assert_close(c_1, gates.i * gates.c_tilde + gates.f * c, rtol=0, atol=1e-15)
    for g in (gates.i, gates.f, gates.o):
        assert torch.all((g > 0) & (g < 1))
    assert torch.all(gates.c_tilde.abs() < 1)
    (h_shut, _), _ = _cell_with("o", -100.0)(x, (h, c), return_gates=True)
    assert h_shut.abs().max() < 1e-40


@pytest.mark.parametrize("reverse", [False, True], ids=["forward", "reverse"])
def test_padding_changes_nothing(reverse):
    """A sequence in a padded batch gives the same output and final state as alone, and zeros past its length."""
    torch.manual_seed(7)
    layer = LSTMLayer(N_INPUT, N_HIDDEN, reverse=reverse).double()
    x = torch.randn(BATCH, TIME, N_INPUT, dtype=torch.float64)  # (batch, time, n_input)
    x_padded = x.clone()
    for b, n in enumerate(UNEVEN):
        x_padded[b, n:] = 1e3  # garbage past the end must not leak in
    out, (h, c) = layer(x_padded, lengths=UNEVEN)
    for b, n in enumerate(UNEVEN):
        out_b, (h_b, c_b) = layer(x[b:b + 1, :n])
        torch.testing.assert_close(out[b:b + 1, :n], out_b, rtol=0, atol=1e-14)
        torch.testing.assert_close(h[b:b + 1], h_b, rtol=0, atol=1e-14)
        torch.testing.assert_close(c[b:b + 1], c_b, rtol=0, atol=1e-14)
        assert torch.all(out[b, n:] == 0)


def test_shapes_and_bad_input():
    """Output (batch, time, n_dir * n_hidden), h_n and c_n (n_layers * n_dir, batch, n_hidden); bad input raises."""
    model = ScratchLSTM(N_INPUT, N_HIDDEN, n_layers=3, bidirectional=True)
    out, (h_n, c_n) = model(torch.randn(BATCH, TIME, N_INPUT))
    assert out.shape == (BATCH, TIME, 2 * N_HIDDEN)
    assert h_n.shape == c_n.shape == (6, BATCH, N_HIDDEN)
    with pytest.raises(ValueError):
        model(torch.randn(BATCH, TIME, N_INPUT + 1))
    with pytest.raises(ValueError):
        model(torch.randn(BATCH, TIME, N_INPUT), lengths=[TIME + 1, 1, 1])
