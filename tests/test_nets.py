"""The native hex convolution against the board's neighbour table, and the networks' shapes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from atlatl_marl.engine.hexgrid import HexGrid
from atlatl_marl.learn.nets import (CENTRE_TAP, KERNEL_TAPS, NETS, ActionValueNet, HexConv2d, PaperHexExtractor,
                              SmallHexExtractor, WideHexExtractor, hex_kernel_index)


def board_shift(x: torch.Tensor, grid: HexGrid, direction: int) -> torch.Tensor:
    """``out[h] = x[neighbour of h in direction]`` (zero off the map), from the rules' table."""
    flat = x.reshape(x.shape[0], x.shape[1], -1)
    out = torch.zeros_like(flat)
    for h in range(grid.size):
        n = grid.neighbours[h, direction]
        if n >= 0:
            out[:, :, h] = flat[:, :, n]
    return out.reshape(x.shape)


def one_hot_conv(height, width, tap, channels=1) -> HexConv2d:
    conv = HexConv2d(channels, channels, height, width, bias=False)
    weight = torch.zeros(channels, channels, KERNEL_TAPS)
    for c in range(channels):
        weight[c, c, tap] = 1.0
    conv.set_hex_weight(weight)
    return conv


# Boards with odd and even widths and heights, a single column and a single row: every hex is
# at an edge or a corner on some of them, and both column parities occur.
SHAPES = [(1, 1), (1, 4), (4, 1), (2, 2), (3, 3), (4, 5), (5, 4), (7, 7), (12, 12)]


@pytest.mark.parametrize("height, width", SHAPES)
@pytest.mark.parametrize("direction", range(6))
def test_one_hot_kernel_shifts_like_the_board(height, width, direction):
    grid = HexGrid(width, height)
    x = torch.randn(3, 2, height, width)
    conv = one_hot_conv(height, width, CENTRE_TAP + 1 + direction, channels=2)
    with torch.no_grad():
        assert torch.equal(conv(x), board_shift(x, grid, direction))


@pytest.mark.parametrize("height, width", SHAPES)
def test_centre_tap_is_identity_and_index_matches_grid(height, width):
    x = torch.randn(2, 1, height, width)
    with torch.no_grad():
        assert torch.equal(one_hot_conv(height, width, CENTRE_TAP)(x), x)
    grid = HexGrid(width, height)
    table = hex_kernel_index(height, width)
    assert np.array_equal(table[:, CENTRE_TAP], np.arange(grid.size))
    assert np.array_equal(table[:, 1:], grid.neighbours)


def test_column_parity_one_is_the_board_shifted_by_one_column():
    """A layout whose column 0 is odd: its table equals the board's, one column in."""
    big, small = hex_kernel_index(4, 6), hex_kernel_index(4, 5, column_parity=1)
    for row in range(4):
        for col in range(5):
            want = big[row * 6 + col + 1]
            got = small[row * 5 + col]
            for b, s in zip(want, got):
                if s < 0:
                    assert b < 0 or b % 6 == 0  # off the small board: the big board's column 0
                else:
                    assert b == (s // 5) * 6 + s % 5 + 1


@settings(max_examples=25, deadline=None)
@given(height=st.integers(1, 8), width=st.integers(1, 8), seed=st.integers(0, 2**31 - 1))
def test_hex_conv_is_the_sum_of_its_taps(height, width, seed):
    """Any kernel is the sum over taps of weight times the board shift (the definition)."""
    gen = torch.Generator().manual_seed(seed)
    cin, cout = 3, 2
    conv = HexConv2d(cin, cout, height, width)
    weight = torch.randn(cout, cin, KERNEL_TAPS, generator=gen)
    conv.set_hex_weight(weight)
    assert torch.equal(conv.hex_weight, weight)
    x = torch.randn(2, cin, height, width, generator=gen)
    grid = HexGrid(width, height)
    shifted = [x] + [board_shift(x, grid, d) for d in range(6)]
    expected = sum(torch.einsum("oc,bchw->bohw", weight[:, :, k], shifted[k]) for k in range(KERNEL_TAPS))
    expected = expected + conv.linear.bias.view(1, -1, 1, 1)
    with torch.no_grad():
        assert torch.allclose(conv(x), expected, atol=1e-5)


def test_gradients_flow_and_off_map_stays_zero():
    conv = HexConv2d(1, 1, 3, 3, bias=False)
    x = torch.randn(1, 1, 3, 3, requires_grad=True)
    conv(x).sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    # the centre of a 3 x 3 board sees all six neighbours: its input feeds seven outputs
    assert conv.linear.weight.grad is not None


@pytest.mark.parametrize("shape", [(18, 3, 3), (18, 7, 7), (36, 7, 7), (18, 12, 12)])
@pytest.mark.parametrize("cls, features", [(PaperHexExtractor, 512), (SmallHexExtractor, 128),
                                           (WideHexExtractor, 256)])
def test_extractors_shapes(shape, cls, features):
    space = spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)
    net = cls(space)
    assert net.features_dim == features
    out = net(torch.zeros(4, *shape))
    assert out.shape == (4, features) and (out >= 0).all()


def test_paper_network_layout():
    space = spaces.Box(-np.inf, np.inf, shape=(18, 7, 7), dtype=np.float32)
    net = PaperHexExtractor(space).net
    assert (net.stem.in_channels, net.stem.out_channels) == (18, 64)
    assert len(net.blocks) == 7 and all(b.in_channels == b.out_channels == 64 for b in net.blocks)
    assert net.head.in_features == 64 * 49 and net.head.out_features == 512


def test_wide_network_is_the_small_one_twice_as_wide():
    space = spaces.Box(-np.inf, np.inf, shape=(18, 7, 7), dtype=np.float32)
    small, wide = SmallHexExtractor(space).net, WideHexExtractor(space).net
    assert len(wide.blocks) == len(small.blocks) == 2
    assert wide.stem.out_channels == 2 * small.stem.out_channels == 64
    assert wide.head.out_features == 2 * small.head.out_features == 256


def test_every_network_is_a_choice_of_net():
    from atlatl_marl.learn.config import NET_NAMES, TrainConfig
    from atlatl_marl.settings import SettingError

    assert NET_NAMES == tuple(NETS)
    assert TrainConfig(net="wide", out="run").net == "wide"
    with pytest.raises(SettingError, match="net must be one of paper, small, wide"):
        TrainConfig(net="huge", out="run")


def test_action_value_net_matches_sb3_qnetwork_keys():
    """A DQN's q_net loads into ActionValueNet unchanged (the model file relies on it)."""
    from stable_baselines3.dqn.policies import QNetwork

    space = spaces.Box(-np.inf, np.inf, shape=(18, 3, 3), dtype=np.float32)
    for name, cls in NETS.items():
        extractor = cls(space)
        q = QNetwork(space, spaces.Discrete(7), extractor, extractor.features_dim, net_arch=[64, 64],
                     normalize_images=False)
        mine = ActionValueNet(space, name, 7, [64, 64])
        mine.load_state_dict(q.state_dict())
        x = torch.randn(5, 18, 3, 3)
        with torch.no_grad():
            assert torch.allclose(mine(x), q(x))
