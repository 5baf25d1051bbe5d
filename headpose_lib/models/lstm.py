"""The LSTM of section 4, equations (1)-(6), written from scratch; checked against torch.nn.LSTM."""

from __future__ import annotations

from typing import NamedTuple, Sequence

import torch
from torch import nn

GATES = ("i", "c", "f", "o")  # the paper's order: input, candidate C~, forget, output
TORCH_GATE_ORDER = ("i", "f", "c", "o")  # how torch packs the rows of weight_ih / weight_hh ("g" is our "c")

State = tuple[torch.Tensor, torch.Tensor]


class LSTMGates(NamedTuple):
    """Gate activations of one step, each (batch, n_hidden): i_t, f_t, o_t and the candidate C~_t."""

    i: torch.Tensor
    f: torch.Tensor
    o: torch.Tensor
    c_tilde: torch.Tensor


class LSTMCell(nn.Module):
    """One LSTM step, eqs. (1)-(6), with separate W_*, U_*, b_* for each gate * in i, c, f, o."""

    def __init__(self, n_input: int, n_hidden: int):
        super().__init__()
        self.n_input, self.n_hidden = n_input, n_hidden
        for g in GATES:
            setattr(self, f"W_{g}", nn.Parameter(torch.empty(n_hidden, n_input)))  # acts on x_t
            setattr(self, f"U_{g}", nn.Parameter(torch.empty(n_hidden, n_hidden)))  # acts on h_{t-1}
            setattr(self, f"b_{g}", nn.Parameter(torch.empty(n_hidden)))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Uniform in +-1/sqrt(n_hidden), as torch.nn.LSTM initialises."""
        bound = self.n_hidden ** -0.5
        for p in self.parameters():
            nn.init.uniform_(p, -bound, bound)

    def project(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """The input half W_* x + b_* of every gate, for x of shape (..., n_input); can be done for all t at once."""
        return {g: x @ getattr(self, f"W_{g}").T + getattr(self, f"b_{g}") for g in GATES}  # each (..., n_hidden)

    def recur(self, wx: dict[str, torch.Tensor], state: State, return_gates: bool = False):
        """Finish one step from the projected input wx (see project) and the previous state (h_{t-1}, C_{t-1})."""
        h_prev, c_prev = state  # each (batch, n_hidden)
        i = torch.sigmoid(wx["i"] + h_prev @ self.U_i.T)  # i_t = σ(W_i x_t + U_i h_{t-1} + b_i)   (eq. 1)
        c_tilde = torch.tanh(wx["c"] + h_prev @ self.U_c.T)  # C~_t = tanh(W_c x_t + U_c h_{t-1} + b_c)   (eq. 2)
        f = torch.sigmoid(wx["f"] + h_prev @ self.U_f.T)  # f_t = σ(W_f x_t + U_f h_{t-1} + b_f)   (eq. 3)
        c = i * c_tilde + f * c_prev  # C_t = i_t * C~_t + f_t * C_{t-1}   (eq. 4)
        o = torch.sigmoid(wx["o"] + h_prev @ self.U_o.T)  # o_t = σ(W_o x_t + U_o h_{t-1} + b_o)   (eq. 5)
        h = o * torch.tanh(c)  # h_t = o_t * tanh(C_t)   (eq. 6)
        if return_gates:
            return (h, c), LSTMGates(i=i, f=f, o=o, c_tilde=c_tilde)
        return h, c

    def forward(self, x_t: torch.Tensor, state: State | None = None, return_gates: bool = False):
        """(h_t, C_t) from x_t (batch, n_input) and (h_{t-1}, C_{t-1}); with return_gates, also the LSTMGates."""
        if state is None:
            zeros = x_t.new_zeros(x_t.shape[0], self.n_hidden)  # (batch, n_hidden)
            state = (zeros, zeros)
        return self.recur(self.project(x_t), state, return_gates)


def _as_lengths(lengths: torch.Tensor | Sequence[int] | None, batch: int, time: int, device) -> torch.Tensor | None:
    """Lengths as a (batch,) long tensor on device, checked to lie in 1..time; None stays None."""
    if lengths is None:
        return None
    lengths = torch.as_tensor(lengths, dtype=torch.long).to(device)
    if lengths.shape != (batch,):
        raise ValueError(f"lengths has shape {tuple(lengths.shape)}, expected ({batch},)")
    if lengths.min() < 1 or lengths.max() > time:
        raise ValueError(f"lengths must lie in 1..{time}, got {lengths.tolist()}")
    return lengths


class LSTMLayer(nn.Module):
    """One direction of one layer: runs an LSTMCell over time, forwards or in reverse, honouring lengths."""

    def __init__(self, n_input: int, n_hidden: int, reverse: bool = False):
        super().__init__()
        self.cell = LSTMCell(n_input, n_hidden)
        self.reverse = reverse

    def forward(self, x: torch.Tensor, lengths=None, state: State | None = None):
        """Output (batch, time, n_hidden) and final (h, c), each (batch, n_hidden), for x (batch, time, n_input).

        With lengths, steps t >= lengths[b] neither update sequence b's state nor produce output (zeros there).
        The reverse direction then starts at each sequence's own last valid step, as packed sequences do.
        """
        batch, time, _ = x.shape
        lengths = _as_lengths(lengths, batch, time, x.device)
        if state is None:
            zeros = x.new_zeros(batch, self.cell.n_hidden)  # (batch, n_hidden)
            state = (zeros, zeros)
        h, c = state
        wx = self.cell.project(x)  # each (batch, time, n_hidden): W_* x_t + b_* for every t at once
        steps = range(time - 1, -1, -1) if self.reverse else range(time)
        outputs = [None] * time
        for t in steps:
            h_new, c_new = self.cell.recur({g: wx[g][:, t] for g in GATES}, (h, c))  # each (batch, n_hidden)
            if lengths is None:
                h, c = h_new, c_new
                outputs[t] = h
            else:
                valid = (t < lengths).unsqueeze(1)  # (batch, 1): is step t inside sequence b?
                h = torch.where(valid, h_new, h)  # past the end the state is carried unchanged
                c = torch.where(valid, c_new, c)
                outputs[t] = torch.where(valid, h_new, torch.zeros_like(h_new))  # (batch, n_hidden)
        return torch.stack(outputs, dim=1), (h, c)  # (batch, time, n_hidden)


class ScratchLSTM(nn.Module):
    """A deep, optionally bidirectional LSTM on batch_first tensors, a drop-in for torch.nn.LSTM(batch_first=True)."""

    def __init__(self, n_input: int, n_hidden: int, n_layers: int = 1, bidirectional: bool = False,
                 dropout: float = 0.0):
        super().__init__()
        self.n_input, self.n_hidden, self.n_layers = n_input, n_hidden, n_layers
        self.bidirectional = bidirectional
        self.n_dir = 2 if bidirectional else 1
        # layers[layer * n_dir + direction], the same order as torch's h_n; direction 1 runs in reverse
        self.layers = nn.ModuleList(
            LSTMLayer(n_input if layer == 0 else self.n_dir * n_hidden, n_hidden, reverse=bool(direction))
            for layer in range(n_layers) for direction in range(self.n_dir))
        self.dropout = nn.Dropout(dropout)  # between layers, not after the last, as in torch.nn.LSTM

    def forward(self, x: torch.Tensor, lengths=None, state: State | None = None):
        """Output (batch, time, n_dir * n_hidden) and (h_n, c_n), each (n_layers * n_dir, batch, n_hidden)."""
        if x.dim() != 3 or x.shape[2] != self.n_input:
            raise ValueError(f"x has shape {tuple(x.shape)}, expected (batch, time, {self.n_input})")
        h_0, c_0 = (None, None) if state is None else state  # each (n_layers * n_dir, batch, n_hidden)
        h_n, c_n = [], []
        for layer in range(self.n_layers):
            if layer > 0:
                x = self.dropout(x)
            outputs = []
            for direction in range(self.n_dir):
                k = layer * self.n_dir + direction
                state_k = None if h_0 is None else (h_0[k], c_0[k])
                out, (h, c) = self.layers[k](x, lengths, state_k)  # (batch, time, n_hidden)
                outputs.append(out)
                h_n.append(h)
                c_n.append(c)
            x = torch.cat(outputs, dim=2)  # (batch, time, n_dir * n_hidden): forward then reverse
        return x, (torch.stack(h_n), torch.stack(c_n))  # (n_layers * n_dir, batch, n_hidden)


def _torch_suffixes(scratch: ScratchLSTM):
    """(index into scratch.layers, torch parameter suffix such as "_l1_reverse") for every layer and direction."""
    return [(layer * scratch.n_dir + d, f"_l{layer}" + ("_reverse" if d else ""))
            for layer in range(scratch.n_layers) for d in range(scratch.n_dir)]


def _check_compatible(scratch: ScratchLSTM, torch_lstm: nn.LSTM) -> None:
    """Raise ValueError unless the two LSTMs have the same sizes, layers and directions."""
    if (torch_lstm.num_layers, torch_lstm.bidirectional, torch_lstm.hidden_size, torch_lstm.input_size) != \
            (scratch.n_layers, scratch.bidirectional, scratch.n_hidden, scratch.n_input):
        raise ValueError(f"shapes differ: {torch_lstm} vs ScratchLSTM({scratch.n_input}, {scratch.n_hidden}, "
                         f"n_layers={scratch.n_layers}, bidirectional={scratch.bidirectional})")
    if not torch_lstm.bias or torch_lstm.proj_size:
        raise ValueError("only torch LSTMs with bias=True and proj_size=0 map onto eqs. (1)-(6)")


def _load_cell(cell: LSTMCell, w_ih, w_hh, b_ih, b_hh, gate_order: Sequence[str]) -> None:
    """Copy torch's packed (4 * n_hidden, ...) weights and two biases into the cell's per-gate parameters."""
    with torch.no_grad():
        for g, w, u, b1, b2 in zip(gate_order, w_ih.chunk(4), w_hh.chunk(4), b_ih.chunk(4), b_hh.chunk(4)):
            getattr(cell, f"W_{g}").copy_(w)  # (n_hidden, n_input)
            getattr(cell, f"U_{g}").copy_(u)  # (n_hidden, n_hidden)
            getattr(cell, f"b_{g}").copy_(b1 + b2)  # torch adds b_ih and b_hh; the paper has one b per gate


def copy_from_torch(scratch: ScratchLSTM | LSTMCell, torch_lstm: nn.LSTM | nn.LSTMCell,
                    gate_order: Sequence[str] = TORCH_GATE_ORDER) -> None:
    """Copy a torch.nn.LSTM (or LSTMCell) into ours; gate_order names torch's four row blocks, e.g. i, f, c, o."""
    if isinstance(scratch, LSTMCell):
        _load_cell(scratch, torch_lstm.weight_ih, torch_lstm.weight_hh, torch_lstm.bias_ih, torch_lstm.bias_hh,
                   gate_order)
        return
    _check_compatible(scratch, torch_lstm)
    for k, s in _torch_suffixes(scratch):
        p = {name: getattr(torch_lstm, name + s) for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")}
        _load_cell(scratch.layers[k].cell, p["weight_ih"], p["weight_hh"], p["bias_ih"], p["bias_hh"], gate_order)


def torch_state_dict(scratch: ScratchLSTM, grad: bool = False) -> dict[str, torch.Tensor]:
    """Our parameters (or, with grad, their gradients) in torch.nn.LSTM's names and packed i, f, g, o layout.

    Our single b_* becomes bias_ih with bias_hh = 0; as gradients, both biases get b_*'s gradient.
    """
    def value(p):
        return p.grad if grad else p.detach()

    out = {}
    for k, s in _torch_suffixes(scratch):
        cell = scratch.layers[k].cell
        out["weight_ih" + s] = torch.cat([value(getattr(cell, f"W_{g}")) for g in TORCH_GATE_ORDER])  # (4H, in)
        out["weight_hh" + s] = torch.cat([value(getattr(cell, f"U_{g}")) for g in TORCH_GATE_ORDER])  # (4H, H)
        bias = torch.cat([value(getattr(cell, f"b_{g}")) for g in TORCH_GATE_ORDER])  # (4 * n_hidden,)
        out["bias_ih" + s] = bias
        out["bias_hh" + s] = bias.clone() if grad else torch.zeros_like(bias)
    return out


def copy_to_torch(scratch: ScratchLSTM, torch_lstm: nn.LSTM) -> None:
    """Copy our parameters into a torch.nn.LSTM of the same shape (the reverse of copy_from_torch)."""
    _check_compatible(scratch, torch_lstm)
    with torch.no_grad():
        for name, value in torch_state_dict(scratch).items():
            getattr(torch_lstm, name).copy_(value)
