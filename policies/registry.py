"""The policies by name, and the spec grammar that builds one: ``NAME[:key=value,...]``.

A spec is a policy's name, optionally followed by ``:`` and its options as ``key=value`` pairs
separated by commas (``mcts:rollouts=1000,rollout=pass-agg``), or a prefixed argument
(``model:PATH``, the rest of the spec taken whole). Every policy declares its options with their
type, default and bounds, so an unknown name, key or value is refused in one line that says what
is accepted, and ``atlatl policies`` lists them all.

Factories are ``"module:attribute"`` strings, imported only when a policy is built, the way
Gymnasium registers its environments: looking a name up imports neither numba (the built-ins'
kernels) nor torch (a trained model), and this package never imports the layers above it.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Union

from .kinds import BUILTIN_KINDS, OPPONENT_RULES, ROLLOUT_KINDS

#: A factory, or the ``"module:function"`` entry point of one.
Factory = Union[Callable[..., Any], str]
#: The longest part of a user's spec an error message repeats.
ECHO_LIMIT = 60


@dataclass(frozen=True)
class Option:
    """One ``key=value`` option of a policy: its type (int, float or a choice) and bounds."""

    name: str
    kind: type  # int, float or str
    default: Any
    help: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()

    def parse(self, policy: str, text: str):
        if self.choices:
            if text not in self.choices:
                raise ValueError(f"{policy}: {self.name} must be one of {', '.join(self.choices)}, got {echo(text)}")
            return text
        what = "an integer" if self.kind is int else "a number"
        try:
            value = self.kind(text)
        except ValueError:
            raise ValueError(f"{policy}: {self.name} must be {what}{self.bounds()}, got {echo(text)}") from None
        if (isinstance(value, float) and not math.isfinite(value)) or \
                (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
            raise ValueError(f"{policy}: {self.name} must be {what}{self.bounds()}, got {echo(text)}")
        return value

    def bounds(self) -> str:
        def shown(x):
            return f"{int(x):,}" if self.kind is int or float(x).is_integer() and abs(x) < 1e7 else f"{x:g}"
        if self.low is not None and self.high is not None:
            return f" in {shown(self.low)}..{shown(self.high)}"
        if self.low is not None:
            return f" >= {shown(self.low)}"
        return ""

    def describe(self) -> str:
        if self.choices:
            values = "|".join(self.choices)
        elif self.kind is str:
            values = "NAME"
        else:
            values = ("N" if self.kind is int else "X") + self.bounds()
        default = "" if self.default is None else f" (default {self.default})"
        return f"{self.name}={values}{default}: {self.help}"


@dataclass(frozen=True)
class PolicyEntry:
    """A registered policy: how to build it, what it is, its options."""

    name: str
    factory: Factory
    summary: str
    options: tuple[Option, ...] = ()
    fast_kind: int | None = None  # runs inside the compiled game loops: its number in policies.kinds
    argument: str | None = None  # a prefixed policy's argument (``model:PATH``): taken whole
    batched: bool = False  # answers many states at once (``act_batch``)
    check: Callable[[dict], None] | None = field(default=None, compare=False)  # options taken together

    def usage(self) -> str:
        if self.argument:
            return f"{self.name}:{self.argument}"
        if self.options:  # its options' names are `atlatl policies`'s to list: a line stays short
            return f"{self.name}[:key=value,...]"
        return self.name


_ENTRIES: dict[str, PolicyEntry] = {}


def register(name: str, factory: Factory, prefixed: bool = False, summary: str = "", options=(),
             batched: bool = False, check=None) -> None:
    """Add a policy: ``factory(seed=..., **options)``, or ``factory(argument, seed=...)`` when
    ``prefixed``; a ``"module:function"`` string is imported when the policy is first built.
    Whether it runs in the compiled loops is not the caller's to say: ``policies.kinds`` declares
    the policies that do."""
    _ENTRIES[name] = PolicyEntry(name, factory, summary, tuple(options), BUILTIN_KINDS.get(name),
                                 "ARGUMENT" if prefixed else None, batched, check)


def echo(text: str) -> str:
    """A user's text quoted for a one-line message: escaped, and cut if long."""
    text = str(text)
    cut = text if len(text) <= ECHO_LIMIT else text[:ECHO_LIMIT] + "..."
    return repr(cut)


def entries() -> list[PolicyEntry]:
    return list(_ENTRIES.values())


def parse_spec(spec: str) -> tuple[PolicyEntry, Any]:
    """The entry a spec names and its arguments: the prefixed argument, or the options as a
    dict with every default filled in. Raises ValueError in one line."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"a policy spec must be a non-empty string, got {echo(spec)}")
    name, sep, rest = spec.partition(":")
    entry = _ENTRIES.get(name)
    if entry is None:
        raise ValueError(f"unknown policy {echo(name)}; choose one of: {', '.join(policy_names())} "
                         "(`atlatl policies` lists their options)")
    if entry.argument:
        if not rest:
            raise ValueError(f"{name} needs its {entry.argument.lower()}: {entry.usage()}")
        return entry, rest
    if sep and not entry.options:
        raise ValueError(f"{name} takes no options, got {echo(rest)}")
    values, given = parse_options(name, entry.options, rest if sep else "")
    if entry.check is not None:
        entry.check(values, given)
    return entry, values


def parse_options(label: str, declared, text: str) -> tuple[dict, set]:
    """``key=value,key=value`` against the :class:`Option` s ``declared``: every value (the
    defaults filled in) and the keys given; ValueError in one line, naming ``label``."""
    options = {o.name: o for o in declared}
    values = {o.name: o.default for o in declared}
    given: set = set()
    for item in text.split(",") if text else ():
        key, eq, value = item.partition("=")
        key = key.strip()
        if key not in options:
            raise ValueError(f"{label}: unknown option {echo(key)}; its options: {', '.join(options) or 'none'}")
        if not eq or not value.strip():
            raise ValueError(f"{label}: option {key} needs a value ({key}=...)")
        if key in given:
            raise ValueError(f"{label}: option {key} is given twice")
        given.add(key)
        values[key] = options[key].parse(label, value.strip())
    return values, given


def canonical_spec(spec: str) -> str:
    """The one way to write the policy a spec names: its registered name, then the options
    whose values differ from their defaults, in the order the policy declares them, each value
    written as it parses (``mcts``, ``mcts:rollouts=1000``, ``mcts:rollouts=1_000`` and
    ``"mcts: rollouts=1000"`` are all ``mcts``); a prefixed argument is kept as given, its
    prefix the first registered for that factory (``dqn:PATH`` is ``model:PATH``). ValueError in
    one line for a bad spec."""
    entry, arguments = parse_spec(spec)
    if entry.argument:
        prefix = next(e.name for e in _ENTRIES.values() if e.argument and e.factory == entry.factory)
        return f"{prefix}:{arguments.strip()}"
    changed = [f"{o.name}={_option_text(arguments[o.name])}" for o in entry.options if arguments[o.name] != o.default]
    return entry.name + (":" + ",".join(changed) if changed else "")


def _option_text(value) -> str:
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)
    return str(value)


def make_policy(spec: str, seed=None):
    """Build the policy a spec names (``pass-agg``, ``mcts:rollouts=100``, ``model:PATH``, ...);
    raise ValueError in one line otherwise."""
    entry, arguments = parse_spec(spec)
    factory = resolve(entry.factory)
    if entry.argument:
        return factory(arguments, seed=seed)
    return factory(seed=seed, **arguments)


def resolve(factory: Factory) -> Callable[..., Any]:
    if isinstance(factory, str):
        module, _, attribute = factory.partition(":")
        return getattr(importlib.import_module(module), attribute)
    return factory


def policy_names() -> list[str]:
    """The names as a user writes them: ``pass-agg``, ``mcts[:...]``, ``model:PATH``, ..."""
    return [e.usage() for e in _ENTRIES.values()]


def compiled_policy_names() -> tuple[str, ...]:
    """The names whose policy runs inside the compiled loops (a built-in with a ``fast_kind``)."""
    return tuple(e.name for e in _ENTRIES.values() if e.fast_kind is not None)


def lockstep_opponent(spec) -> bool:
    """Whether the lockstep vector env can play the policy ``spec`` names as its opponent: a
    compiled built-in by name; a valid spec of a policy whose class says it lends its kernels to
    a loop with these options (``lends_room(options)``: the searches, whose kernels are lent
    their work arrays, ``policies.search.OpponentRoom``); or a policy that answers many states
    at once (``batched``: the models and ``az``), which the env asks from Python for all its
    games waiting on it, between its compiled calls. Asking the class imports its module."""
    if not isinstance(spec, str):
        return False
    if spec in compiled_policy_names():
        return True
    try:
        entry, values = parse_spec(spec)
    except ValueError:
        return False
    if entry.batched:
        return True
    if entry.argument:
        return False
    lends = getattr(resolve(entry.factory), "lends_room", None)
    return bool(lends is not None and lends(values))


def is_model_name(spec: str) -> bool:
    """Whether ``spec`` names a policy that answers in batches (a trained model)."""
    name, sep, _ = str(spec).partition(":")
    entry = _ENTRIES.get(name)
    return bool(sep) and entry is not None and entry.batched


def describe_policies() -> str:
    """Every policy, what it is and its options: the text of ``atlatl policies``."""
    lines = []
    for e in _ENTRIES.values():
        lines.append(f"{e.usage()}")
        lines.append(f"    {e.summary}")
        for o in e.options:
            lines.append(f"    {o.describe()}")
    return "\n".join(lines)


# -- the search policies' options ------------------------------------------------------------------
MAX_ROLLOUTS = 1_000_000
MAX_MS = 600_000
MAX_NODES = 10_000_000
DEFAULT_NODES = 1_000_000
ROLLOUT_HELP = ("the play-out policy for both sides: random = Atlatl's UCT rollout (a uniform draw among "
                "the faction's legal actions, pass included), random-actor = the random policy, or a "
                "built-in policy's name")

#: What a search's work per decision is bounded by, and when Ctrl-C is seen (docs/reliability.md).
SEARCH_BOUND_HELP = ("one decision works at most {bound} steps (a step: a selection, a play-out's start or one "
                     "of its decisions; 1-2 us at L = 8, about 8 us on the largest board), in compiled calls of "
                     "about 5 ms each, between which Ctrl-C is seen; as the lockstep env's opponent (a compiled "
                     "loop) a decision runs whole, and Ctrl-C waits for the env's step")
FLAT_MC_OPTIONS = (
    Option("rollouts", int, 32, "play-outs of each legal action; " + SEARCH_BOUND_HELP.format(
        bound="legal actions x rollouts x (1 + phases x units)"), 1, MAX_ROLLOUTS),
    Option("rollout", str, "pass-agg", ROLLOUT_HELP, choices=tuple(ROLLOUT_KINDS)),
)
MCTS_OPTIONS = (
    Option("rollouts", int, 1000, "rollouts from the root per search; " + SEARCH_BOUND_HELP.format(
        bound="rollouts x (1 + phases x units)"), 1, MAX_ROLLOUTS),
    Option("ms", float, None, "a time budget per search in milliseconds instead of rollouts= "
                              "(games then depend on the machine's speed), kept to within a few ms: a play-out "
                              "unfinished at the deadline is left out, and a search that finished none passes",
           1, MAX_MS),
    Option("rollout", str, "random", ROLLOUT_HELP, choices=tuple(ROLLOUT_KINDS)),
    Option("c", float, None, "the UCB constant (default: the scenario's score range / sqrt(2), as Atlatl)",
           0, 1e12),
    Option("nodes", int, DEFAULT_NODES, "the most tree nodes kept (memory: about 64 bytes a node)", 2, MAX_NODES),
    Option("evaluator", str, None, "a Python evaluator registered with policies.search.register_evaluator: its "
                                   "values (and priors) instead of the play-outs"),
)

BEST_RESPONSE_OPTIONS = (
    Option("opponent", str, "pass-agg", "the rule the solver answers (optimal: both sides optimal, the minimax "
                                        "value)", choices=("pass-agg", "shootback", "passive", "optimal")),
    Option("memory", float, 256.0, "the transposition table's memory bound in MiB", 1, 1e6),
    Option("seconds", float, None, "a time budget per decision; when spent the move is chosen on bounds", 0.001,
           1e6),
)


AZ_OPTIONS = (
    Option("model", str, None, "the network that guides the search: a model file, or a committed model's name "
                               "(best-L5; `atlatl models`)"),
    Option("sims", int, 16, "simulations a decision (each one leaf, one row of a batched forward pass; a "
                            "game's tree takes up to 64 bytes x actions x sims)", 1, 10_000),
    Option("rollouts", int, 4, "compiled play-outs from each leaf, their mean its value (0: the network's "
                               "value head alone)", 0, 10_000),
    Option("mix", float, None, "the play-outs' share of a leaf's value beside the value head's (default: 1 with "
                               "rollouts, else 0)", 0, 1),
    Option("c", float, 0.6, "the PUCT constant, for values scaled to -1..1 by half the score range (0.6 "
                              "measured above 1.25 and 3 at L = 5, docs/search.md)", 0, 1e6),
    Option("temperature", float, 1.0, "the softmax temperature of the network's outputs as priors", 1e-3, 1e3),
    Option("rollout", str, "pass-agg", ROLLOUT_HELP, choices=tuple(ROLLOUT_KINDS)),
    Option("opponent", str, "search", "the other faction's decisions: searched (PUCT over its actions), or played "
                                      "as the named rule, its fire-target draws as chance nodes (a best "
                                      "response to that rule)", choices=("search",) + OPPONENT_RULES),
    Option("root", str, "puct", "the root's choice of child: puct as below it, or gumbel, Gumbel MuZero's "
                                "sequential halving over considered= actions drawn by Gumbel-top-k",
           choices=("puct", "gumbel")),
    Option("considered", int, 16, "the actions root=gumbel considers (mctx's default 16)", 2, 1024),
    Option("gumbel_scale", float, 1.0, "the Gumbel noise's scale in root=gumbel's draw (0: the likeliest "
                                         "considered= actions)", 0, 1e6),
)


def _one_budget(values: dict, given: set) -> None:
    if "ms" in given and "rollouts" in given:
        raise ValueError("mcts: give rollouts= or ms=, not both (ms= is a time budget per search)")


def _register_builtins() -> None:

    register("pass-agg", "policies.pass_agg:PassAgg",
             summary="the paper's rule-based agent, as Atlatl runs it: fire if it can, else move towards "
                     "the enemy and the cities")
    register("random", "policies.random_actor:RandomActor",
             summary="Atlatl's random actor: the first unit that can act takes one of its moves or shots "
                     "at random")
    register("random-uniform", "policies.random_actor:RandomUniform",
             summary="the learner's 7 actions drawn uniformly once per unit and phase; an illegal draw "
                     "does nothing")
    register("passive", "policies.simple_ais:Passive",
             summary="Atlatl's passive: always passes")
    register("shootback", "policies.simple_ais:Shootback",
             summary="Atlatl's shootback: fires at an enemy in range where it can, else passes; never moves")
    register("flat-mc", "policies.search:FlatMonteCarlo", options=FLAT_MC_OPTIONS,
             summary="flat Monte Carlo: each legal action of the unit on move scored by K play-outs to "
                     "the end, the best mean taken")
    register("mcts", "policies.search:UCTSearch", options=MCTS_OPTIONS, check=_one_budget,
             summary="Atlatl's UCT search over both factions' faction-level actions; plays the best "
                     "line while on move. With its default random rollouts (Atlatl's) it is weak, below "
                     "Pass-Agg from L = 4 on (docs/search.md); rollout=pass-agg makes it strong")
    register("best-response", "policies.search.exact:BestResponse", options=BEST_RESPONSE_OPTIONS,
             summary="the exact solver's optimal move: the best response to a built-in rule (its fire-target "
                     "draws averaged), or minimax play (opponent=optimal); small boards")
    register("az", "atlatl_marl.learn.model_policy:make_az_policy", options=AZ_OPTIONS, batched=True,
             summary="a network-guided search: PUCT over the env's decisions with a model's priors, each leaf "
                     "valued by its value head and/or play-outs; the searches of many games run in lockstep, "
                     "one forward pass for all their leaves (docs/search.md)")
    for prefix in ("model", "dqn"):
        _ENTRIES[prefix] = PolicyEntry(prefix, "atlatl_marl.learn.model_policy:make_model_policy",
                                       "a trained model file (DQN or PPO), loaded without running code "
                                       "from it" + (" (the same as model:PATH)" if prefix == "dqn" else ""),
                                       argument="PATH", batched=True)
    _ENTRIES["openspiel"] = PolicyEntry("openspiel", "atlatl_marl.openspiel:make_openspiel_policy",
                                        "OpenSpiel's bots (the openspiel extra): mcts[,simulations=N,rollouts=R,"
                                        "c=C,solve=0|1], alphabeta[,depth=D], random (docs/openspiel.md)",
                                        argument="BOT[,key=value,...]")


_register_builtins()
