"""Environments: thin adapters from the rules to the RL interfaces.

* :mod:`.aec`: the PettingZoo AEC env (``atlatl_marl.env()`` / ``atlatl_marl.raw_env``);
* :mod:`.single_agent`: one faction's decisions as a Gymnasium env, the opponent built in;
* :mod:`.vector`: many single-agent games stepped in lockstep inside compiled kernels;
* :mod:`.stacking`: frame stacking for both, and its mirror for trained policies;
* :mod:`.make`: many single-agent games as an SB3 VecEnv (lockstep wherever it can).
"""

from atlatl_marl.envs.make import lockstep_supports, make_env_fn, make_vec_env
from atlatl_marl.envs.single_agent import SingleAgentEnv

__all__ = ["SingleAgentEnv", "lockstep_supports", "make_env_fn", "make_vec_env"]
