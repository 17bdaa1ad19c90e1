"""A search guided by an evaluator's priors and values, many games' trees in lockstep (``az``).

The tree is over the env's own decisions, one a node: a node's children are the legal actions
of the unit on move there (blue's or red's), and a decision with one legal action is played
through, not stored. Each simulation

1. descends from the root by PUCT, ``mean + c * scale * prior * sqrt(N) / (1 + n)``, each
   child's mean taken from the side of the faction that chose it; an unvisited child's mean is
   its parent's (first-play urgency as in Leela Zero, which does not favour either side);
2. asks the Python evaluator (:class:`~.evaluators.Evaluator`) for the leaf's priors and value:
   the leaves of all the trees in one call, so that a network scores them in one forward pass;
3. expands the leaf with all its children at once, and backs up its value: the evaluator's,
   or the mean of ``rollouts`` compiled play-outs from the leaf, or ``mix`` of the two (the
   play-out's share), as Atlatl's AlphaZero adapter adds a Pass-Agg play-out to the network's
   value.

With ``opponent=RULE`` (``pass-agg``, ``shootback``, ``passive``) the other faction's decisions
are not searched but played as that rule plays them: where the rule draws among ``n`` fire
targets the node is a chance node of ``n`` children, of weight ``1 / n`` each, which the
descents visit in turn (the least visited first), and elsewhere its one decision is played
through. The tree is then a best response to that rule, as the exact solver's expectimax is:
the simulations go to the searching faction's own decisions.

With ``root=gumbel`` the root follows Gumbel MuZero's sequential halving (Danihelka et al.,
2022) in place of PUCT: after the root's expansion, ``considered`` actions are drawn without
replacement by Gumbel-top-k over the log-priors (the noise times ``gumbel_scale``: 0 takes the
``considered`` likeliest, as mctx's deterministic play does), and the simulations left are shared out in
``ceil(log2 m)`` phases, each visiting every action still in equally, then keeping the better
half by ``g + log prior + sigma(q)``, ``sigma(q) = (c_visit + max visits) * c_scale * q`` with
``q`` the actions' completed means scaled to 0..1 over the root's children (``c_visit`` 50,
``c_scale`` 1, mctx's defaults). Below the root the descent is PUCT. The decision is, among the
most visited actions, the one of highest ``g + log prior + sigma(q)``.

``scale`` is half the game's score range (:func:`~.tree.merit_of` times sqrt 2, over 2), so
that ``c`` means what it means for values in -1..1. The decision is the root's most visited
child, the higher mean on ties. Every search draws from a generator seeded by the policy's seed
and the position itself, so a game searched alone and in a batch of many gets the same
decisions, and the searches of a batch do not depend on one another.
"""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple, Sequence

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.random_stream import GeneratorStream, as_stream
from atlatl_marl.engine.rules import BLUE, CLOCK_FACTION, CLOCK_ON_MOVE, apply_decision
from atlatl_marl.engine.state import copy_dynamic

from .actions import legal_codes, new_moves
from .chance import RULES, opponent_outcomes
from .evaluators import Evaluator, Leaf, new_play_out, position_value
from .policy import check_count, check_rollout
from .tree import backup, expand, new_tree, tree_start
from .uct import merit_constant

#: The most simulations a search may run (its tree holds up to ``sims x actions`` nodes of about
#: 64 bytes: 4.5 MB a game at 10,000 with 7 actions, and ``act_batch`` holds one tree a game), and
#: the most play-outs a leaf.
MAX_SIMULATIONS = 10_000
MAX_LEAF_ROLLOUTS = 10_000
#: Play-outs of one leaf run in calls of at most this many, so Ctrl-C is seen between them.
PLAY_OUTS_A_CALL = 16
#: Gumbel MuZero's constants of ``sigma(q)`` (mctx's defaults).
GUMBEL_C_VISIT = 50.0
GUMBEL_C_SCALE = 1.0
#: The most actions ``root=gumbel`` may consider.
MAX_CONSIDERED = 1024
#: ``opponent=search``: the tree searches the other faction's decisions as its own.
SEARCHED = -1
#: What ``opponent=`` may name: the tree searches the other faction, or plays it as a rule.
OPPONENT_MODELS = {"search": SEARCHED, **RULES}
#: How the root chooses its child: PUCT as every node, or Gumbel MuZero's sequential halving.
ROOTS = ("puct", "gumbel")


@kernel(allocates=False)
def play_forced(static, work, mask, scratch, codes):
    """Play the decisions of ``work`` that have only one legal action, until one has a choice
    or the game is over."""
    while work.clock[CLOCK_ON_MOVE] >= 0:
        if legal_codes(static, work, mask, scratch, codes) != 1:
            return
        apply_decision(codes[0], static, work, scratch)


@kernel(allocates=False)
def _guided_child(tree, node, c):
    """``node``'s child of highest PUCT merit (the first on ties); unvisited children count at
    their parent's mean from their own side."""
    sqrt_visits = math.sqrt(tree.visits[node])
    parent_mean = 0.0
    if tree.visits[node] > 0:
        parent_mean = tree.side[node] * tree.total[node] / tree.visits[node]  # blue's side
    best_child = -1
    best = -math.inf
    child = tree.first_child[node]
    while child >= 0:
        visits = tree.visits[child]
        mean = tree.total[child] / visits if visits > 0 else tree.side[child] * parent_mean
        merit = mean + c * tree.prior[child] * sqrt_visits / (1 + visits)
        if merit > best:
            best = merit
            best_child = child
        child = tree.next_sibling[child]
    return best_child


@kernel(allocates=False)
def _chance_child(tree, node):
    """``node``'s least visited child, the first on ties: outcomes of equal weight, in turn."""
    best_child = -1
    fewest = -1
    child = tree.first_child[node]
    while child >= 0:
        if best_child < 0 or tree.visits[child] < fewest:
            fewest = tree.visits[child]
            best_child = child
        child = tree.next_sibling[child]
    return best_child


@kernel(allocates=False)
def guided_descend(static, root, work, tree, c, mask, scratch, codes, opponent, outcomes, weights, stream,
                   root_child):
    """Copy the root position into ``work`` and descend by PUCT to a node without children,
    applying each decision (and the forced ones after it); return that node. ``root_child``,
    where it is not -1, is the root's child to take first (the Gumbel root's choice).

    With ``opponent`` a rule's kind (not ``SEARCHED``) the other faction's decisions are that
    rule's: a decision it draws (several fire targets) is a chance node, expanded here with its
    outcomes of weight ``1 / n`` (``outcomes`` and ``weights`` are room for them) and visited
    least visited first; one it does not draw is played through. Where the tree has no room for
    a chance node's outcomes the descent stops there, and that position is the leaf. ``stream``
    is lent to the rule, which never draws from it here."""
    copy_dynamic(work, root)
    me = root.clock[CLOCK_FACTION]
    rng = as_stream(stream)
    node = 0
    while work.clock[CLOCK_ON_MOVE] >= 0:
        if opponent != SEARCHED and work.clock[CLOCK_FACTION] != me:
            n = opponent_outcomes(opponent, static, work, rng, outcomes, scratch)
            if n == 1:
                apply_decision(outcomes[0], static, work, scratch)
            else:
                if tree.children[node] == 0:
                    for k in range(n):
                        weights[k] = 1.0 / n
                    if not expand(tree, node, work, outcomes, n, weights):
                        return node
                node = _chance_child(tree, node)
                apply_decision(tree.action[node], static, work, scratch)
        else:
            if tree.children[node] == 0:
                break
            node = root_child if node == 0 and root_child >= 0 else _guided_child(tree, node, c)
            apply_decision(tree.action[node], static, work, scratch)
        play_forced(static, work, mask, scratch, codes)
    return node


@kernel(allocates=False)
def play_out_total(evaluator, static, leaf, work, rng, moves, rollouts):
    """The sum of ``rollouts`` compiled play-outs (blue's final score) from ``leaf``."""
    total = 0.0
    for _ in range(rollouts):
        copy_dynamic(work, leaf)
        total += position_value(evaluator, static, work, rng, moves)
    return total


@kernel(allocates=False)
def play_out_total_on_stream(evaluator, static, leaf, work, stream, moves, rollouts):
    """``play_out_total`` drawing from the generator state ``stream`` (see ``GeneratorStream``)."""
    return play_out_total(evaluator, static, leaf, work, as_stream(stream), moves, rollouts)


def leaf_mix(mix: float | None, rollouts: int) -> float:
    """The play-outs' share of a leaf's value: ``mix``, or by default all of it with play-outs
    and none without; ValueError for a share of play-outs there are none of."""
    if mix is None:
        return 1.0 if rollouts else 0.0
    if not (isinstance(mix, (int, float)) and 0.0 <= mix <= 1.0):
        raise ValueError(f"mix must be a number in 0..1, got {mix!r}")
    if mix > 0 and not rollouts:
        raise ValueError("mix > 0 is the play-outs' share of a leaf's value: it needs rollouts >= 1")
    return float(mix)


class RootResult(NamedTuple):
    """What one search found at its root, over the action space of the unit on move."""

    action: int  # the decision: the most visited child, the higher mean on ties
    visits: np.ndarray  # int64: each action's visits (0: illegal or unvisited)
    means: np.ndarray  # float64: each visited action's mean for the faction on move (NaN: not visited)
    value: float  # the root's mean for the faction on move
    priors: np.ndarray  # float64: the evaluator's prior of each legal action (0 elsewhere)


def root_mean(tree, side: float) -> float:
    """The mean of the values backed up to the root, from the side ``side`` (+1 blue, -1 red)."""
    return side * tree.side[0] * tree.total[0] / max(1, tree.visits[0])


class _SequentialHalving:
    """Gumbel MuZero's root for one search (see the module's docstring): which root child each
    simulation after the root's expansion takes, and the decision."""

    def __init__(self, tree, rng: np.random.Generator, considered: int, budget: int, gumbel_scale: float = 1.0):
        children = []
        child = int(tree.first_child[0])
        while child >= 0:
            children.append(child)
            child = int(tree.next_sibling[child])
        self.tree = tree
        self.children = np.array(children, np.int64)
        self.side = float(tree.side[self.children[0]])  # the root faction's: it chose them
        priors = np.maximum(tree.prior[self.children], 1e-300)
        # g + log prior: the Gumbel-top-k draw, and the decision's first two terms
        self.base = gumbel_scale * rng.gumbel(size=len(children)) + np.log(priors)
        m = min(considered, len(children))
        self.remaining = list(np.argsort(-self.base, kind="stable")[:m])
        self.phases = max(1, math.ceil(math.log2(m))) if m > 1 else 1
        self.budget = max(1, budget)
        self.queue: list[int] = []
        self._plan()

    def _plan(self) -> None:
        per_action = max(1, self.budget // (self.phases * len(self.remaining)))
        self.queue = [k for _ in range(per_action) for k in self.remaining]

    def scores(self) -> np.ndarray:
        """``g + log prior + sigma(q)`` of every root child."""
        tree, kids = self.tree, self.children
        visits = tree.visits[kids].astype(np.float64)
        root_value = root_mean(tree, self.side)
        means = np.where(visits > 0, tree.total[kids] / np.maximum(visits, 1), root_value)
        spread = means.max() - means.min()
        scaled = (means - means.min()) / spread if spread > 1e-12 else np.zeros_like(means)
        return self.base + (GUMBEL_C_VISIT + visits.max()) * GUMBEL_C_SCALE * scaled

    def next_child(self) -> int:
        """The root child the next simulation takes."""
        if not self.queue:
            if self.phases > 1 and len(self.remaining) > 1:
                scores = self.scores()
                ranked = sorted(self.remaining, key=lambda k: -scores[k])
                self.remaining = ranked[:math.ceil(len(ranked) / 2)]
                self.phases -= 1
                self._plan()
            else:
                scores = self.scores()
                self.queue = [max(self.remaining, key=lambda k: scores[k])]
        return int(self.children[self.queue.pop(0)])

    def decision(self) -> int:
        """Among the most visited root children, the one of highest ``g + log prior + sigma(q)``."""
        visits = self.tree.visits[self.children]
        scores = np.where(visits == visits.max(), self.scores(), -np.inf)
        return int(self.tree.action[self.children[int(np.argmax(scores))]])


class _Search:
    """One tree of a lockstep batch: its root, work position, generator and arrays."""

    def __init__(self, state: GameState, capacity: int, rng: np.random.Generator, c: float, space):
        self.root, self.rng, self.space = state, rng, space
        # the play-outs draw from the generator's state as compiled code reads it (much faster
        # than a Generator handed to a kernel); the search's generator is not drawn from after
        self.stream = GeneratorStream().take(rng).copy()
        self.tree = new_tree(capacity)
        self.leaf = state.clone()
        self.c = c * space.scale
        self.codes = np.empty(state.game.num_actions, np.int64)
        self.halving: _SequentialHalving | None = None
        tree_start(self.tree, -1)


class _Space:
    """Work arrays of one game's shapes, shared by the trees of a batch (used one at a time)."""

    def __init__(self, game, rollout: int):
        self.game = game
        # half the game's score range: values in -1..1 once divided by it
        self.scale = merit_constant(game) * math.sqrt(2.0) / 2.0
        self.moves = new_moves(game)
        self.play_out = new_play_out(rollout)
        self.work = game.new_initial_state().dynamic
        self.mask = np.zeros(game.num_actions, np.int8)
        self.scratch = np.zeros((2, game.grid.size), np.int64)
        # a rule's outcomes: at most one a fire target, an enemy unit
        self.outcomes = np.zeros(max(1, game.num_units), np.int64)
        self.weights = np.zeros(max(1, game.num_units))


class GuidedSearch:
    """``az``: PUCT over the env's decisions with an evaluator's priors and values (see the
    module's docstring); ``act_batch`` searches many positions in lockstep."""

    def __init__(self, evaluator: Evaluator, sims: int = 16, rollouts: int = 4, mix: float | None = None,
                 c: float = 0.6, rollout: str = "pass-agg", opponent: str = "search", root: str = "puct",
                 considered: int = 16, gumbel_scale: float = 1.0, seed=None, name: str | None = None):
        self.evaluator = evaluator
        self.sims = check_count("sims", sims, 1, MAX_SIMULATIONS)
        self.rollouts = check_count("rollouts", rollouts, 0, MAX_LEAF_ROLLOUTS)
        if not (isinstance(c, (int, float)) and 0 <= c < math.inf):
            raise ValueError(f"c must be a finite number >= 0, got {c!r}")
        self.c = float(c)
        self.mix = leaf_mix(mix, self.rollouts)
        self.rollout_name, self.rollout = rollout, check_rollout(rollout)
        if opponent not in OPPONENT_MODELS:
            raise ValueError(f"opponent must be one of {', '.join(OPPONENT_MODELS)}, got {opponent!r}")
        self.opponent = OPPONENT_MODELS[opponent]
        if root not in ROOTS:
            raise ValueError(f"root must be one of {', '.join(ROOTS)}, got {root!r}")
        self.root = root
        self.considered = check_count("considered", considered, 2, MAX_CONSIDERED)
        if not (isinstance(gumbel_scale, (int, float)) and 0 <= gumbel_scale < math.inf):
            raise ValueError(f"gumbel_scale must be a finite number >= 0, got {gumbel_scale!r}")
        self.gumbel_scale = float(gumbel_scale)
        self.name = name or f"az:sims={self.sims},rollouts={self.rollouts}"
        self._seed = 0
        self.reset(seed)
        self._spaces: dict[int, _Space] = {}
        self.searches = 0
        self.simulations_run = 0
        self.rollouts_run = 0

    def reset(self, seed=None) -> None:
        """A new seed for the searches' generators (None keeps the one it has)."""
        if seed is None:
            return
        if isinstance(seed, np.random.Generator):
            seed = int(seed.integers(2**63))
        elif isinstance(seed, np.random.SeedSequence):
            seed = int(seed.generate_state(2, np.uint64)[0])
        self._seed = int(seed) % 2**64

    def _space(self, game) -> _Space:
        space = self._spaces.get(id(game))
        if space is None or space.game is not game:
            if len(self._spaces) > 64:
                self._spaces.clear()
            space = self._spaces[id(game)] = _Space(game, self.rollout)
        return space

    def position_rng(self, state: GameState, seed: int | None = None) -> np.random.Generator:
        """The generator of a search from ``state``: the policy's seed (or ``seed``, what
        ``reset`` would have made it) and the position."""
        digest = 0
        for array in state.dynamic:
            digest = zlib.crc32(np.ascontiguousarray(array).tobytes(), digest)
        own_seed = self._seed if seed is None else int(seed) % 2**64
        return np.random.default_rng([own_seed, digest, state.game.num_units, state.game.grid.size])

    def search_batch(self, states: Sequence[GameState], seeds: Sequence[int] | None = None) -> list[RootResult]:
        """Search every state (each with a unit on move) for ``sims`` simulations, in lockstep;
        ``seeds[i]``, where given, is state ``i``'s game's seed in place of the policy's (the
        lockstep vector env's games each have their own, as if each had its own policy)."""
        if seeds is not None and len(seeds) != len(states):
            raise ValueError(f"{len(seeds)} seeds for {len(states)} states")
        searches = []
        for i, state in enumerate(states):
            if state.unit_on_move < 0:
                raise ValueError("the game is over: no unit is on move")
            capacity = (self.sims + 1) * state.game.num_actions + 1
            if self.opponent != SEARCHED:  # room for chance nodes: a full tree stops growing, no more
                capacity += (self.sims + 1) * 2 * state.game.num_units
            rng = self.position_rng(state, None if seeds is None else seeds[i])
            searches.append(_Search(state, capacity, rng, self.c, self._space(state.game)))
        for _ in range(self.sims):
            self._simulate(searches)
        self.searches += len(searches)
        return [self._result(s) for s in searches]

    def _simulate(self, searches: list[_Search]) -> None:
        leaves, asked = [], []
        for s in searches:
            static, sp = s.root.game.static, s.space
            root_child = s.halving.next_child() if s.halving is not None else -1
            node = s.root.run(guided_descend, static, s.root.dynamic, s.leaf.dynamic, s.tree, s.c, sp.mask,
                              sp.scratch, s.codes, self.opponent, sp.outcomes, sp.weights, s.stream, root_child)
            n = 0
            if s.leaf.unit_on_move >= 0:
                n = s.root.run(legal_codes, static, s.leaf.dynamic, sp.mask, sp.scratch, s.codes)
                asked.append(len(leaves))
            leaves.append((node, n))
        values = np.array([s.leaf.score for s in searches], np.float64)  # a terminal's: its final score
        if asked:
            batch = [Leaf(searches[i].leaf.clone(), searches[i].codes[:leaves[i][1]].copy(), searches[i].rng)
                     for i in asked]
            estimates, priors = self.evaluator.evaluate(batch)
            if priors is None:
                raise ValueError("the az search needs an evaluator that gives priors")
            for j, i in enumerate(asked):
                s, (node, n) = searches[i], leaves[i]
                value = float(estimates[j]) if estimates is not None else math.nan
                if self.rollouts:
                    played = self._play_outs(s)
                    self.rollouts_run += self.rollouts
                    value = played if self.mix == 1.0 else (1.0 - self.mix) * value + self.mix * played
                if not math.isfinite(value):
                    raise ValueError("the evaluator gave no finite value for a leaf: give the search rollouts= "
                                     "(play-outs) or an evaluator with values")
                values[i] = value
                if self.opponent == SEARCHED or s.leaf.faction_on_move == s.root.faction_on_move:
                    expand(s.tree, node, s.leaf.dynamic, s.codes, n, np.asarray(priors[j], np.float64))
                    if node == 0 and self.root == "gumbel":
                        s.halving = _SequentialHalving(s.tree, s.rng, self.considered, self.sims - 1,
                                                       self.gumbel_scale)
                # else a modelled opponent's chance node the full tree had no room for: a leaf only
        for s, (node, _), value in zip(searches, leaves, values):
            backup(s.tree, node, float(value))
        self.simulations_run += len(searches)

    def _play_outs(self, s: _Search) -> float:
        """The mean of ``rollouts`` play-outs from the leaf, in calls of :data:`PLAY_OUTS_A_CALL`
        (the same draws as one call: each goes on with the search's stream)."""
        sp, total = s.space, 0.0
        for first in range(0, self.rollouts, PLAY_OUTS_A_CALL):
            total += s.root.run(play_out_total_on_stream, sp.play_out, s.root.game.static, s.leaf.dynamic, sp.work,
                                s.stream, sp.moves, min(PLAY_OUTS_A_CALL, self.rollouts - first))
        return total / self.rollouts

    def _result(self, s: _Search) -> RootResult:
        tree, actions = s.tree, s.root.game.num_actions
        visits = np.zeros(actions, np.int64)
        means = np.full(actions, np.nan)
        priors = np.zeros(actions)
        child = int(tree.first_child[0])
        while child >= 0:
            a = int(tree.action[child])
            visits[a] = tree.visits[child]
            priors[a] = tree.prior[child]
            if visits[a]:
                means[a] = tree.total[child] / tree.visits[child]
            child = int(tree.next_sibling[child])
        side = 1.0 if s.root.faction_on_move == BLUE else -1.0
        value = root_mean(tree, side)
        if not visits.any():  # one simulation: the root expanded, no child visited yet
            action = int(np.argmax(np.where(priors > 0, priors, -1.0)))
        elif s.halving is not None:
            action = s.halving.decision()
        else:
            ranked = np.lexsort((-np.nan_to_num(means, nan=-np.inf), -visits))
            action = int(ranked[0])
        return RootResult(action, visits, means, float(value), priors)

    # -- the policy protocol ------------------------------------------------------------------

    def act_batch(self, states: Sequence[GameState], seeds: Sequence[int] | None = None) -> list[int]:
        """The decision from each state; ``seeds``: see :meth:`search_batch`."""
        return [r.action for r in self.search_batch(states, seeds)]

    def act(self, state: GameState) -> int:
        return self.act_batch([state])[0]

    def act_with_values(self, state: GameState) -> tuple[int, np.ndarray]:
        """The decision and each action's value for the faction on move, for a teacher's labels:
        a visited action's mean, an unvisited legal one the root's mean (the completed values of
        Gumbel MuZero, with the root's mean for the mixed value), -inf where illegal."""
        return self.act_with_values_batch([state])[0]

    def act_with_values_batch(self, states: Sequence[GameState]) -> list[tuple[int, np.ndarray]]:
        """``act_with_values`` for many states, in one lockstep search."""
        results = self.search_batch(states) if states else []
        return [(r.action, completed_values(r, s.legal_action_mask())) for r, s in zip(results, states)]

    def __repr__(self) -> str:
        return f"GuidedSearch({self.name!r})"


def completed_values(result: RootResult, mask: np.ndarray) -> np.ndarray:
    """``result``'s means for the legal actions, the root's mean where an action was not
    visited, -inf where it is illegal."""
    values = np.where(np.isnan(result.means), result.value, result.means)
    return np.where(np.asarray(mask).astype(bool), values, -np.inf)


__all__ = ["GuidedSearch", "MAX_LEAF_ROLLOUTS", "leaf_mix", "MAX_SIMULATIONS", "OPPONENT_MODELS", "RootResult",
           "ROOTS", "SEARCHED", "completed_values",
           "guided_descend", "play_forced", "play_out_total", "play_out_total_on_stream"]
