"""Hex convolutions in plain torch, the paper's residual network, a small CPU network and a wider one.

A 7-hex kernel (a hex and its six neighbours, HexagDLy's ``kernel_size=1``) is an ordinary
linear map once each hex's neighbourhood is gathered: :class:`HexConv2d` gathers the centre and
directions 0..5 through a precomputed index table (off-map neighbours read a zero pad slot) and
applies one ``Linear(7 * C_in, C_out)``. The table follows Atlatl's offset layout (odd columns
half a hex lower, see :mod:`atlatl_marl.engine.hexgrid`); ``column_parity=1`` serves a layout whose
column 0 behaves as an odd column. Tests prove a kernel one-hot on direction ``d`` shifts the
input exactly as the board's neighbour table does, at both parities and at the edges.

Inside the networks activations stay channels-last, ``(batch, hexes, channels)``, so the gather
is one ``index_select`` and the convolution one matrix product, with no permutes between layers.

The extractors are SB3 ``BaseFeaturesExtractor`` subclasses; use them with
``normalize_images=False`` (the planes are floats in about 0..1, not images).
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from atlatl_marl.engine.hexgrid import NEIGHBOUR_OFFSETS

#: The kernel's taps: the centre, then directions 0..5 (N, NE, SE, S, SW, NW).
KERNEL_TAPS = 7
CENTRE_TAP = 0

#: The paper's network: 64 channels, a first hex conv then 7 residual ones, 512 features.
PAPER_CHANNELS = 64
PAPER_RESIDUAL_LAYERS = 7
PAPER_FEATURES = 512
#: The small CPU network.
SMALL_CHANNELS = 32
SMALL_RESIDUAL_LAYERS = 2
SMALL_FEATURES = 128
#: The small network at twice its width (for the capacity study): 64 channels, 2 residual, 256 features.
WIDE_CHANNELS = 64
WIDE_RESIDUAL_LAYERS = 2
WIDE_FEATURES = 256


def hex_kernel_index(height: int, width: int, column_parity: int = 0) -> np.ndarray:
    """``(height * width, 7)`` flat indices of each hex and its neighbours, ``-1`` off the map.

    Column ``c`` uses the offsets of parity ``(c + column_parity) % 2``.
    """
    table = np.full((height * width, KERNEL_TAPS), -1, dtype=np.int64)
    for row in range(height):
        for col in range(width):
            h = row * width + col
            table[h, CENTRE_TAP] = h
            for d, (dc, dr) in enumerate(NEIGHBOUR_OFFSETS[(col + column_parity) % 2]):
                c, r = col + dc, row + dr
                if 0 <= c < width and 0 <= r < height:
                    table[h, CENTRE_TAP + 1 + d] = r * width + c
    return table


class HexConv2d(nn.Module):
    """Hex convolution with the 7-hex kernel on an ``height x width`` offset grid, stride 1.

    ``forward`` takes ``(B, C_in, H, W)`` like ``nn.Conv2d``; :meth:`forward_flat` works on
    channels-last ``(B, H * W, C_in)`` and is what the networks chain.
    """

    def __init__(self, in_channels: int, out_channels: int, height: int, width: int,
                 bias: bool = True, column_parity: int = 0):
        super().__init__()
        self.in_channels, self.out_channels = int(in_channels), int(out_channels)
        self.height, self.width = int(height), int(width)
        self.hexes = self.height * self.width
        table = hex_kernel_index(self.height, self.width, column_parity)
        table[table < 0] = self.hexes  # the zero pad slot appended in forward_flat
        self.register_buffer("gather_index", torch.as_tensor(table.reshape(-1)), persistent=False)
        # Weight columns are ordered (tap, in_channel): the gathered block's memory order.
        self.linear = nn.Linear(KERNEL_TAPS * self.in_channels, self.out_channels, bias=bias)

    @property
    def hex_weight(self) -> torch.Tensor:
        """The kernel as ``(C_out, C_in, 7)``, taps ordered centre, directions 0..5 (a view)."""
        return self.linear.weight.view(self.out_channels, KERNEL_TAPS, self.in_channels).permute(0, 2, 1)

    @torch.no_grad()
    def set_hex_weight(self, weight: torch.Tensor) -> None:
        """Set the kernel from a ``(C_out, C_in, 7)`` tensor."""
        self.linear.weight.copy_(weight.permute(0, 2, 1).reshape(self.out_channels, -1))

    def forward_flat(self, x: torch.Tensor) -> torch.Tensor:
        batch = x.shape[0]
        padded = torch.cat([x, x.new_zeros(batch, 1, self.in_channels)], dim=1)
        gathered = padded.index_select(1, self.gather_index)
        return self.linear(gathered.view(batch, self.hexes, KERNEL_TAPS * self.in_channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch = x.shape[0]
        flat = x.reshape(batch, self.in_channels, self.hexes).transpose(1, 2)
        out = self.forward_flat(flat)
        return out.transpose(1, 2).reshape(batch, self.out_channels, self.height, self.width)


class HexResNet(nn.Module):
    """Hex conv ``C_in -> channels`` with ReLU, then ``layers`` residual blocks
    ``x = relu(x + hexconv(x))``, flatten, ``Linear`` to ``features``, ReLU."""

    def __init__(self, in_channels: int, height: int, width: int, channels: int, layers: int,
                 features: int, column_parity: int = 0):
        super().__init__()
        self.stem = HexConv2d(in_channels, channels, height, width, column_parity=column_parity)
        self.blocks = nn.ModuleList(
            HexConv2d(channels, channels, height, width, column_parity=column_parity)
            for _ in range(layers))
        self.head = nn.Linear(channels * height * width, features)
        self.in_channels = in_channels
        self.hexes = height * width

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        batch = obs.shape[0]
        x = obs.reshape(batch, self.in_channels, self.hexes).transpose(1, 2)
        x = torch.relu(self.stem.forward_flat(x))
        for block in self.blocks:
            x = torch.relu(x + block.forward_flat(x))
        return torch.relu(self.head(x.reshape(batch, -1)))


class _HexExtractor(BaseFeaturesExtractor):
    channels = PAPER_CHANNELS
    layers = PAPER_RESIDUAL_LAYERS
    features = PAPER_FEATURES

    def __init__(self, observation_space, features_dim: int | None = None, channels: int | None = None,
                 layers: int | None = None, column_parity: int = 0):
        features_dim = int(features_dim or self.features)
        super().__init__(observation_space, features_dim)
        c, h, w = observation_space.shape
        self.net = HexResNet(c, h, w, int(channels or self.channels),
                             self.layers if layers is None else int(layers), features_dim, column_parity)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.net(observations)


class PaperHexExtractor(_HexExtractor):
    """The paper's network: 64-channel hex convs (1 + 7 residual), flatten, Linear 512, ReLU."""


class SmallHexExtractor(_HexExtractor):
    """A CPU-sized network: 32-channel hex convs (1 + 2 residual), flatten, Linear 128, ReLU."""

    channels = SMALL_CHANNELS
    layers = SMALL_RESIDUAL_LAYERS
    features = SMALL_FEATURES


class WideHexExtractor(_HexExtractor):
    """The small network's depth at twice its width: 64-channel hex convs (1 + 2 residual), Linear 256."""

    channels = WIDE_CHANNELS
    layers = WIDE_RESIDUAL_LAYERS
    features = WIDE_FEATURES


#: Extractor classes by ``--net`` name (the choices of ``--net``, :data:`atlatl_marl.learn.config.NET_NAMES`).
NETS = {"paper": PaperHexExtractor, "small": SmallHexExtractor, "wide": WideHexExtractor}


def mlp(in_features: int, hidden: list[int] | tuple[int, ...], out_features: int,
        activation: str = "relu") -> nn.Sequential:
    """``Linear, act, ..., Linear`` with SB3's ``create_mlp`` layout (so state dicts match)."""
    act = {"relu": nn.ReLU, "tanh": nn.Tanh}[activation]
    layers: list[nn.Module] = []
    width = in_features
    for size in hidden:
        layers += [nn.Linear(width, size), act()]
        width = size
    layers.append(nn.Linear(width, out_features))
    return nn.Sequential(*layers)


class ActionValueNet(nn.Module):
    """Extractor plus head: one score per action (Q-values for DQN, logits for PPO), and with
    ``value_hidden`` a value head beside it on the same features (a policy-value network).

    Its state dict keys (``features_extractor.*``, ``q_net.*``) are those of SB3's DQN
    ``QNetwork``, so a trained DQN's ``q_net`` loads as it is; the value head's are ``v_net.*``.
    ``forward`` gives the action scores alone, so a policy-value network plays as any model.
    """

    def __init__(self, observation_space, net: str, n_actions: int, net_arch=(64, 64),
                 activation: str = "relu", extractor_kwargs: dict | None = None,
                 value_hidden: list[int] | tuple[int, ...] | None = None):
        super().__init__()
        self.features_extractor = NETS[net](observation_space, **(extractor_kwargs or {}))
        self.q_net = mlp(self.features_extractor.features_dim, list(net_arch), n_actions, activation)
        self.v_net = None if value_hidden is None else mlp(self.features_extractor.features_dim,
                                                           list(value_hidden), 1, activation)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.q_net(self.features_extractor(obs))

    def policy_value(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The action scores and the value head's output ``(batch,)``, from one pass of the extractor."""
        if self.v_net is None:
            raise ValueError("this network has no value head")
        features = self.features_extractor(obs)
        return self.q_net(features), self.v_net(features).squeeze(-1)
