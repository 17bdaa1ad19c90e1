"""What every env shares: the default board and observation, and observation boxes that print in
one line."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from atlatl_marl import observations as obs_module
from atlatl_marl.engine.source import ScenarioSource

#: The board of ``atlatl_marl.env()`` and the other envs when neither ``size`` nor ``scenario``
#: is given: the paper's generated 5 x 5 board.
DEFAULT_SIZE = 5
#: The observation of every env, ``atlatl train`` and ``atlatl sweep`` unless told otherwise.
DEFAULT_OBSERVATION = obs_module.DEFAULT_OBSERVATION


def scenario_source(size, scenario) -> ScenarioSource:
    """The envs' :class:`ScenarioSource`: ``size``, ``scenario`` or, with neither, the default board."""
    if size is None and scenario is None:
        size = DEFAULT_SIZE
    return ScenarioSource.of(size, scenario)


#: Most per-channel exceptions a bound's one-line summary names.
MAX_NAMED_CHANNELS = 4


def bound_summary(bound: np.ndarray) -> str:
    """One line for an array of per-element bounds: its value if uniform; for channels-first
    arrays whose channels are each uniform, the common value and the channels that differ
    (``0.0 (channel 12: -118.0)``); otherwise its range."""
    bound = np.asarray(bound)
    if bound.size == 0:
        return "[]"
    if np.all(bound == bound.flat[0]):
        return str(bound.flat[0])
    if bound.ndim >= 2:
        channels = bound.reshape(bound.shape[0], -1)
        if np.all(channels == channels[:, :1]):
            values, counts = np.unique(channels[:, 0], return_counts=True)
            common = values[np.argmax(counts)]
            others = [f"channel {c}: {str(v)}" for c, v in enumerate(channels[:, 0]) if v != common]
            if len(others) > MAX_NAMED_CHANNELS:
                others = others[:MAX_NAMED_CHANNELS] + [f"{len(others) - MAX_NAMED_CHANNELS} more"]
            return f"{str(common)} ({', '.join(others)})"
    return f"{str(bound.min())}..{str(bound.max())}"


def observation_box(low, high, shape=None, dtype=np.float32) -> spaces.Box:
    """A Gymnasium ``Box`` whose ``repr`` is one line even with per-element bounds (Gymnasium
    prints such bounds in full: hundreds of lines for one observation). ``low`` and ``high``
    keep every element's bound."""
    box = spaces.Box(low, high, shape=shape, dtype=dtype)
    box.low_repr, box.high_repr = bound_summary(box.low), bound_summary(box.high)
    return box
