"""The built-in policies' kind numbers: what the compiled loops dispatch on (``policies.builtin``).

One table for the registry, the classes' ``fast_kind`` and the kernels; importing it costs
nothing (no numba), so looking a policy up stays cheap.
"""

PASS_AGG, RANDOM, RANDOM_UNIFORM, PASSIVE, SHOOTBACK = 0, 1, 2, 3, 4
#: Every built-in policy's kind by its registered name.
BUILTIN_KINDS = {"pass-agg": PASS_AGG, "random": RANDOM, "random-uniform": RANDOM_UNIFORM, "passive": PASSIVE,
                 "shootback": SHOOTBACK}
#: A search's rollout policies by the name a spec gives (``rollout=NAME``). ``random`` there is
#: the rollout of Atlatl's UCT, a uniform draw among the faction's legal actions (pass included),
#: and ``random-actor`` is the ``random`` policy (Atlatl's random actor).
UNIFORM_ROLLOUT = -1
ROLLOUT_KINDS = {"random": UNIFORM_ROLLOUT, "pass-agg": PASS_AGG, "random-actor": RANDOM,
                 "random-uniform": RANDOM_UNIFORM, "passive": PASSIVE, "shootback": SHOOTBACK}
