"""The compiled policies, declared once: each built-in that runs inside the compiled game loops,
by its registered name, and the number those loops dispatch on (``policies.builtin``).

The registry's entries, the policy objects' ``fast_kind`` and the loops' checks all read
:data:`BUILTIN_KINDS`; ``builtin.policy_decision`` answers ``UNKNOWN_KIND`` for any number it has
no kernel for, and a test checks that it has one for every number here. Importing this costs
nothing (no numba), so looking a policy up stays cheap.
"""

PASS_AGG, RANDOM, RANDOM_UNIFORM, PASSIVE, SHOOTBACK = 0, 1, 2, 3, 4
#: Every compiled policy's kind by its registered name.
BUILTIN_KINDS = {"pass-agg": PASS_AGG, "random": RANDOM, "random-uniform": RANDOM_UNIFORM, "passive": PASSIVE,
                 "shootback": SHOOTBACK}
#: The rules a search can model the other faction as (the exact solver's opponents, ``az``'s
#: ``opponent=``): each is certain but for a uniform draw among several fire targets.
OPPONENT_RULES = ("pass-agg", "shootback", "passive")
#: What ``policy_decision`` answers for a number that is not a kind (never a legal action).
UNKNOWN_KIND = -100
#: A search's rollout policies by the name a spec gives (``rollout=NAME``). ``random`` there is
#: the rollout of Atlatl's UCT, a uniform draw among the faction's legal actions (pass included),
#: and ``random-actor`` is the ``random`` policy (Atlatl's random actor).
UNIFORM_ROLLOUT = -1
ROLLOUT_KINDS = {"random": UNIFORM_ROLLOUT, "pass-agg": PASS_AGG, "random-actor": RANDOM,
                 "random-uniform": RANDOM_UNIFORM, "passive": PASSIVE, "shootback": SHOOTBACK}


def compiled_kind(policy) -> int | None:
    """The compiled loops' number for a policy object: its name's entry in :data:`BUILTIN_KINDS`,
    None for a policy with no kernel. A policy object that names a number itself (``fast_kind``)
    must name one of these; anything else is refused rather than played some other way."""
    kind = getattr(policy, "fast_kind", None)
    if kind is not None and kind not in BUILTIN_KINDS.values():
        raise ValueError(f"{policy!r} names the compiled kind {kind!r}, which no kernel plays; "
                         f"the kinds: {BUILTIN_KINDS}")
    return kind
