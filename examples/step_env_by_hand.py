"""Step the PettingZoo AEC env by hand: look at the board, the mask, and play one policy each side.

    python examples/step_env_by_hand.py --size 4 --seed 1
"""

import argparse

import numpy as np

import atlatl_marl
from policies import make_policy

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--size", type=int, default=4)
parser.add_argument("--seed", type=int, default=1)
args = parser.parse_args()

env = atlatl_marl.env(size=args.size, render_mode="ansi")
env.reset(seed=args.seed)
print(env.render())

# Blue plays Atlatl's random actor, red plays Pass-Agg; both read the rules' state.
players = {"blue": make_policy("random", seed=args.seed), "red": make_policy("pass-agg", seed=args.seed + 1)}
state = env.unwrapped.game_state
returns = {"blue": 0.0, "red": 0.0}
for step, agent in enumerate(env.agent_iter()):
    observation, reward, termination, truncation, info = env.last()
    returns[agent] += reward
    if termination or truncation:
        env.step(None)  # dead step: every agent gets its last reward, then leaves
        continue
    mask = observation["action_mask"]
    action = players[agent].act(state)
    if step < 6:
        unit = state.game.scenario.units[state.unit_on_move]
        print(f"{agent}: unit {unit.name!r} on move, legal actions {np.flatnonzero(mask).tolist()}, plays {action}")
    env.step(action)
print(env.render())
print(f"final returns: blue {returns['blue']:+.1f}, red {returns['red']:+.1f} (blue's score {state.score:+.1f})")
