"""``atlatl policies``: every policy a spec can name, what it is, and its options."""

from __future__ import annotations

HELP = "list every policy and its options (the specs that --blue, --red and --policies take)"
DESCRIPTION = ("List every policy that `atlatl pit`, `play`, `league` and `train --opponent` accept, "
               "with its options. A spec is NAME, NAME:key=value,key=value (e.g. "
               "mcts:rollouts=1000,rollout=pass-agg) or model:PATH. `atlatl play` also takes human.")
#: The player that is no policy: a person at the page of ``atlatl play``.
HUMAN_LINE = "human\n    a person at the page of `atlatl play` (either side, or both); not a policy, so only there"


def add_options(p) -> None:
    pass


def run(args) -> int:
    from policies import describe_policies

    print(describe_policies())
    print(HUMAN_LINE)
    return 0
