"""Pit two policies head-to-head in Python, the way `atlatl pit` does.

    python examples/pit_two_policies.py --blue random --red pass-agg --size 5 --games 200
"""

import argparse

from atlatl_marl.play import ScenarioSource, pit, play_game, start_game
from policies import make_policy

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--blue", default="pass-agg")
parser.add_argument("--red", default="pass-agg")
parser.add_argument("--size", type=int, default=5)
parser.add_argument("--games", type=int, default=200)
parser.add_argument("--seed", type=int, default=0)
args = parser.parse_args()

# 1. One game, by hand: a generated scenario, two seeded policies, the rules' state.
game, rng = start_game(ScenarioSource(size=args.size), args.seed, 0)  # game 0 of the run below
state = game.new_initial_state()
blue, red = make_policy(args.blue, rng), make_policy(args.red, rng)
record = play_game(state, blue, red, record=True)
print(f"one game: blue's score {record.score:+.1f} after {record.decisions} decisions")
print("its first decisions:", [(e.kind, e.unit, e.action) for e in record.events[:5]])

# 2. Many games, with the same per-game seeds as the command line.
result = pit(args.blue, args.red, ScenarioSource(size=args.size), args.games, seed=args.seed)
s = result.summary()
print(f"{args.games} games: mean {s['mean']:+.1f} +- {s['sem']:.1f} (sem), blue wins {s['blue_wins']}, "
      f"draws {s['draws']}, red wins {s['red_wins']}, {s['games_per_s']:.0f} games/s")
