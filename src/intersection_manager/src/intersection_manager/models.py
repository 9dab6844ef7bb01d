"""FailureNet networks and the MLP baselines; every one maps features to a logit d, hat z = sigmoid(d).

Learnable parameter counts (checked by the unit tests) for L = 20:

==================  ==================================================  ======
kind                architecture                                        params
==================  ==================================================  ======
lstm                LSTM(3, 64) -> 64-64-64-1 ReLU MLP decoder on h_T   26,049
gru                 GRU(3, 64) -> same decoder                          21,633
cfc                 ncps CfC(3, AutoNCP(28, 16)) -> Linear(16, 1)        1,953
mlp                 60 local poses -> 64 -> 64 -> 1                      8,129
speed-mlp           20 speeds -> 64 -> 64 -> 1                           5,569
fft-mlp             30 FFT magnitudes -> 64 -> 64 -> 1                   6,209
==================  ==================================================  ======

CfC: the CfC core with AutoNCP(28, 16) alone has exactly the paper's 1,936 parameters (dense
weight matrices; the NCP sparsity mask is a frozen buffer-like parameter and is not counted); a
Linear(16, 1) readout from the 16 motor neurons adds 17. (AutoNCP(26, 19) + Linear(19, 1) would
also total 1,936, but 28 units / 16 motor neurons is the configuration the paper names.)
The CfC runs with ``timespans=None``: ncps's ``CfC.forward`` squeezes a [B, T] timespan tensor
into shape [B], which broadcasts wrongly against the [B, units] state for batch > 1. Windows are
uniformly sampled, so the elapsed time per step is the constant 1 (one sample period, 1/rate_hz s).
"""
from __future__ import annotations

import torch
from torch import nn

MODEL_KINDS = ("lstm", "gru", "cfc", "mlp", "speed-mlp", "fft-mlp")
FEATURIZER_OF = {"lstm": "sequence", "gru": "sequence", "cfc": "sequence",
                 "mlp": "flat", "speed-mlp": "speed", "fft-mlp": "fft"}
DISPLAY_NAMES = {"lstm": "FailureNet-LSTM", "gru": "FailureNet-GRU", "cfc": "FailureNet-CfC",
                 "mlp": "MLP", "speed-mlp": "Speed + MLP", "fft-mlp": "FFT + MLP"}


def mlp(sizes, dropout: float = 0.0) -> nn.Sequential:
    """Linear layers of ``sizes`` with ReLU (and optional dropout) between them, none after the last."""
    layers = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
            if dropout > 0:
                layers.append(nn.Dropout(dropout))
    return nn.Sequential(*layers)


class RecurrentNet(nn.Module):
    """LSTM or GRU encoder over [B, L, 3] features; the MLP decoder reads the last hidden state."""

    def __init__(self, cell: str = "lstm", input_size: int = 3, hidden_size: int = 64,
                 decoder: tuple = (64, 64), dropout: float = 0.0):
        super().__init__()
        rnn = {"lstm": nn.LSTM, "gru": nn.GRU}[cell]
        self.rnn = rnn(input_size, hidden_size, batch_first=True)
        self.decoder = mlp([hidden_size, *decoder, 1], dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.rnn(x)
        return self.decoder(out[:, -1]).squeeze(-1)


class CfCNet(nn.Module):
    """ncps CfC with an AutoNCP wiring over [B, L, 3] features; Linear readout of the motor neurons."""

    def __init__(self, input_size: int = 3, units: int = 28, motor_neurons: int = 16,
                 wiring_seed: int = 22222):
        super().__init__()
        from ncps.torch import CfC
        from ncps.wirings import AutoNCP

        self.cfc = CfC(input_size, AutoNCP(units, motor_neurons, seed=wiring_seed),
                       batch_first=True, return_sequences=False)
        self.readout = nn.Linear(motor_neurons, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        motor, _ = self.cfc(x, timespans=None)  # see the module docstring: never pass timespans
        return self.readout(motor).squeeze(-1)


class MLPNet(nn.Module):
    """MLP on flat features [B, D]."""

    def __init__(self, input_dim: int, hidden: tuple = (64, 64), dropout: float = 0.0):
        super().__init__()
        self.net = mlp([input_dim, *hidden, 1], dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


def build_model(kind: str, L: int = 20, **arch) -> nn.Module:
    """A fresh model of ``kind`` for windows of L poses; ``arch`` are the architecture keys of train.yaml."""
    if kind not in MODEL_KINDS:
        raise ValueError(f"unknown model type {kind!r}; expected one of {', '.join(MODEL_KINDS)}")
    if kind in ("lstm", "gru"):
        return RecurrentNet(kind, 3, int(arch.get("hidden_size", 64)),
                            tuple(arch.get("decoder", (64, 64))), float(arch.get("dropout", 0.0)))
    if kind == "cfc":
        return CfCNet(3, int(arch.get("units", 28)), int(arch.get("motor_neurons", 16)),
                      int(arch.get("wiring_seed", 22222)))
    input_dim = {"mlp": 3 * L, "speed-mlp": L, "fft-mlp": 3 * (L // 2)}[kind]
    return MLPNet(input_dim, tuple(arch.get("hidden", (64, 64))), float(arch.get("dropout", 0.0)))


ARCH_KEYS = {"lstm": ("hidden_size", "decoder", "dropout"), "gru": ("hidden_size", "decoder", "dropout"),
             "cfc": ("units", "motor_neurons", "wiring_seed"), "mlp": ("hidden", "dropout"),
             "speed-mlp": ("hidden", "dropout"), "fft-mlp": ("hidden", "dropout")}


def architecture_of(kind: str, config: dict) -> dict:
    """The architecture keys of a resolved training config for ``kind`` (saved in checkpoints)."""
    return {k: config[k] for k in ARCH_KEYS[kind] if k in config}


def count_parameters(model: nn.Module) -> int:
    """Number of learnable (requires_grad) parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
