"""Frame stacking: SuperSuit's for the single-agent env and the AEC env, and its mirror for a
trained policy that builds its own observations.

A policy trained on stacked frames must see the same stack at play time; :class:`FrameHistory`
builds it from single frames exactly as :func:`frame_stack` does (a test compares them).
"""

from __future__ import annotations

import gymnasium
import numpy as np


def frame_stack(env: gymnasium.Env, stack: int) -> gymnasium.Env:
    """SuperSuit's frame stacking along the channel axis (the first), reset to copies of the
    first frame. :class:`FrameHistory` reproduces it for a trained policy.

    SuperSuit hands back the same stack array on every call (updated in place); the copy keeps
    an observation a caller holds from changing under it (Gymnasium's checker rejects that).
    """
    import supersuit

    stacked = supersuit.frame_stack_v2(env, stack_size=int(stack), stack_dim=0)
    return gymnasium.wrappers.TransformObservation(stacked, np.copy, stacked.observation_space)


class FrameHistory:
    """The last ``stack`` observations concatenated on the channel axis, as :func:`frame_stack`
    builds them: the first frame of a game fills every slot."""

    def __init__(self, stack: int):
        self.stack = int(stack)
        self.frames: list[np.ndarray] = []

    def push(self, frame: np.ndarray) -> np.ndarray:
        if not self.frames:
            self.frames = [frame] * self.stack
        else:
            self.frames = self.frames[1:] + [frame]
        return np.concatenate(self.frames, axis=0) if self.stack > 1 else frame


def aec_frame_stack(env, stack: int = 4, dtype=None):
    """Frame stacking (and optionally a dtype) for the AEC env, keeping its action masks.

    SuperSuit's ``frame_stack_v2`` and ``dtype_v0`` accept only Box or Discrete observations, so
    they refuse the AEC env's ``{"observation", "action_mask"}`` dicts. This applies SuperSuit's
    own stacking (``supersuit.utils.frame_stack``, channel axis first, the first frame repeated)
    to the ``"observation"`` entry and passes the mask through untouched. As in SuperSuit's AEC
    wrappers, an agent's stack takes a new frame each time the agent is selected.
    """
    from gymnasium import spaces as gspaces
    from pettingzoo.utils import BaseWrapper
    from supersuit.utils.frame_stack import stack_init, stack_obs, stack_obs_space

    class MaskedFrameStack(BaseWrapper):
        def __init__(self, inner):
            super().__init__(inner)
            self._stack = int(stack)
            self._inner_spaces = {a: inner.observation_space(a)["observation"] for a in inner.possible_agents}
            self._spaces = {}
            for a, box in self._inner_spaces.items():
                stacked = stack_obs_space(box, self._stack, 0)
                if dtype is not None:
                    stacked = gspaces.Box(stacked.low.astype(dtype), stacked.high.astype(dtype), dtype=dtype)
                self._spaces[a] = gspaces.Dict({"observation": stacked,
                                                "action_mask": inner.observation_space(a)["action_mask"]})
            self._stacks: dict = {}
            self._fresh: dict = {}

        def observation_space(self, agent):
            return self._spaces[agent]

        def reset(self, seed=None, options=None):
            super().reset(seed=seed, options=options)
            self._stacks = {a: stack_init(self._inner_spaces[a], self._stack, 0) for a in self.possible_agents}
            self._fresh = {a: True for a in self.possible_agents}
            self._take_frame()

        def step(self, action):
            super().step(action)
            if self.agents:
                self._take_frame()

        def _take_frame(self):
            agent = self.agent_selection
            frame = self.env.observe(agent)["observation"]
            box = self._inner_spaces[agent]
            for _ in range(self._stack if self._fresh[agent] else 1):
                self._stacks[agent] = stack_obs(self._stacks[agent], frame, box, self._stack, 0)
            self._fresh[agent] = False

        def observe(self, agent):
            inner = self.env.observe(agent)
            stacked = np.array(self._stacks[agent], dtype=dtype if dtype is not None else None)
            return {"observation": stacked, "action_mask": inner["action_mask"]}

    return MaskedFrameStack(env)
