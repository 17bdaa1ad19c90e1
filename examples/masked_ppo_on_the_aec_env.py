"""sb3-contrib's MaskablePPO on the unchanged PettingZoo env, through a PettingZoo BaseWrapper.

This is the pattern of PettingZoo's action-masking tutorial, as a client written for any AEC env
would use it: a ``pettingzoo.utils.BaseWrapper`` gives ``atlatl_marl.env(...)`` a Gymnasium face
(``reset`` and ``step`` return one agent's observation, ``action_mask()`` its legal actions) and
sb3-contrib's ``ActionMasker`` hands the mask to ``MaskablePPO``. The learner is blue; red's
decisions are played inside ``step`` by one of this project's policies, so that every transition
PPO sees is blue's, with blue's own score change as its reward.

    python examples/masked_ppo_on_the_aec_env.py --size 3 --steps 20000 --games 200

(The project's own trainer, ``atlatl train --algo maskable-ppo``, runs the same algorithm over 64
lockstep games and is much faster; this script shows the env working with a client unchanged.)
"""

import argparse
import time

import gymnasium
import numpy as np
from pettingzoo.utils import BaseWrapper
from sb3_contrib import MaskablePPO
from sb3_contrib.common.wrappers import ActionMasker
from stable_baselines3.common.callbacks import BaseCallback

import atlatl_marl
from policies import make_policy

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--size", type=int, default=3, help="board size L")
parser.add_argument("--observation", default="local", choices=["local", "global"])
parser.add_argument("--opponent", default="pass-agg", help="red's policy")
parser.add_argument("--steps", type=int, default=20_000, help="PPO's training steps (blue's decisions)")
parser.add_argument("--games", type=int, default=200, help="evaluation games against the opponent")
parser.add_argument("--seed", type=int, default=0)


class BlueAgainstPolicy(BaseWrapper, gymnasium.Env):
    """One faction of an AEC env as a single-agent Gymnasium env (a BaseWrapper that is also a
    ``gymnasium.Env``, as the tutorial does it); the other faction's moves
    are played by ``opponent`` (an object with ``act(game_state)``)."""

    def __init__(self, env, opponent, learner="blue"):
        super().__init__(env)
        self.opponent, self.learner = opponent, learner
        # what SB3 reads: the learner's spaces, without the mask (the mask goes by action_mask())
        self.observation_space = env.observation_space(learner)["observation"]
        self.action_space = env.action_space(learner)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed, options=options)
        self.opponent.reset(seed)
        self._reward = 0.0
        self._play_opponent()
        return self._observation(), {}

    def step(self, action):
        self._reward = 0.0
        self._step_and_collect(int(action))
        self._play_opponent()
        _, _, terminated, truncated, _ = self.last(observe=False)
        return self._observation(), self._reward, terminated, truncated, {}

    def action_mask(self):
        return self.observe(self.learner)["action_mask"].astype(bool)

    def _play_opponent(self):
        while self.agent_selection != self.learner:
            _, _, terminated, truncated, _ = self.last(observe=False)
            if terminated or truncated:
                return
            self._step_and_collect(self.opponent.act(self.unwrapped.game_state))

    def _step_and_collect(self, action):
        """One AEC step; the learner's reward of that step (``rewards`` holds every agent's)."""
        super().step(action)
        self._reward += self.rewards[self.learner]

    def _observation(self):
        return self.observe(self.learner)["observation"]


class Progress(BaseCallback):
    """A line every tenth of the training (on any output, a terminal or a log)."""

    def __init__(self, total: int):
        super().__init__()
        self.total, self.every, self.next = total, max(1, total // 10), max(1, total // 10)
        self.start = time.monotonic()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next:
            self.next += self.every
            elapsed = time.monotonic() - self.start
            print(f"  {self.num_timesteps:,} of {self.total:,} steps, {elapsed:.0f} s "
                  f"({self.num_timesteps / elapsed:.0f} steps/s)", flush=True)
        return True


def evaluate(model, args) -> np.ndarray:
    """Blue's final scores in ``args.games`` games of the trained model against the opponent, on
    the plain AEC env (the mask from the observation, as any PettingZoo client would)."""
    env = atlatl_marl.env(size=args.size, observation=args.observation)
    opponent = make_policy(args.opponent, seed=args.seed + 1)
    scores = []
    for game in range(args.games):
        env.reset(seed=10_000 + game)
        opponent.reset(10_000 + game)
        for agent in env.agent_iter():
            obs, _, terminated, truncated, _ = env.last()
            if terminated or truncated:
                action = None
            elif agent == "blue":
                action, _ = model.predict(obs["observation"], action_masks=obs["action_mask"].astype(bool),
                                          deterministic=True)
                action = int(action)
            else:
                action = opponent.act(env.unwrapped.game_state)
            env.step(action)
        scores.append(env.unwrapped.game_state.score)
    return np.array(scores)


def main():
    args = parser.parse_args()
    env = BlueAgainstPolicy(atlatl_marl.env(size=args.size, observation=args.observation),
                            make_policy(args.opponent, seed=args.seed))
    env = ActionMasker(env, lambda e: e.action_mask())
    assert isinstance(env, gymnasium.Env)
    model = MaskablePPO("MlpPolicy", env, n_steps=256, batch_size=64, seed=args.seed, verbose=0)
    print(f"training MaskablePPO for {args.steps:,} steps as blue against {args.opponent} at L = {args.size} "
          f"({args.observation} observation)", flush=True)
    model.learn(total_timesteps=args.steps, callback=Progress(args.steps))
    print(f"playing {args.games} evaluation games", flush=True)
    scores = evaluate(model, args)
    sem = scores.std(ddof=1) / np.sqrt(len(scores)) if len(scores) > 1 else 0.0
    print(f"MaskablePPO ({args.steps} steps, {args.observation} observation) against {args.opponent} at "
          f"L = {args.size}: mean score {scores.mean():+.1f} (standard error {sem:.1f}) over {len(scores)} games")


if __name__ == "__main__":
    main()
