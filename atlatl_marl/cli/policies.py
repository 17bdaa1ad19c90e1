"""``atlatl policies``: every policy a spec can name, what it is, and its options."""

from __future__ import annotations

HELP = "list every policy and its options (the specs that --blue, --red and --policies take)"
DESCRIPTION = ("List every policy that `atlatl pit`, `play`, `league` and `train --opponent` accept, "
               "with its options. A spec is NAME, NAME:key=value,key=value (e.g. "
               "mcts:rollouts=1000,rollout=pass-agg) or model:PATH.")


def add_options(p) -> None:
    pass


def run(args) -> int:
    from policies import describe_policies

    print(describe_policies())
    return 0
