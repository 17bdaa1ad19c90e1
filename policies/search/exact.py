"""The exact solver: blue's (or red's) exact best response to a built-in policy, and the minimax value.

Atlatl's combat is deterministic, so against a fixed rule such as Pass-Agg the only chance left
is the rule's uniform choice among fire targets. The best response is then an expectimax:

* the solver's faction (``me``) maximises its side of the score over its decisions;
* the opponent's decisions are its rule (``pass_agg_decision``, ``shootback_decision``, or a
  skip for ``passive``), applied one unit on move at a time as the env asks them, skips and
  re-asks included; where the rule draws among ``n`` fire targets (``draw_integer(rng, 0, n)``
  with ``n > 1``) the ``n`` outcomes are averaged with weight ``1 / n`` each, in the order the
  rule lists them. None of these rules keeps memory between decisions, so a position (the
  engine's ``GameDynamic``) is the whole key;
* with ``opponent="optimal"`` both factions optimise: the minimax value, as Atlatl's
  ``server/solver.py`` computes it.

**Actions.** The solver's faction decides with the search's faction-level actions
(``policies.search.faction_actions`` / ``apply_faction_action``: pass, or one unit's move or fire
for every unit that can still act and has not been skipped). Skipping units one decision at a
time and then acting with a later unit ends in the same position as that unit's faction-level
action, and skipping every unit is the pass, so the faction-level tree reaches exactly the
positions the env's unit-level skips reach, without the intermediate skip positions; a test
checks it against a unit-level brute force in plain Python. The opponent's rule runs unit by
unit on the engine's own ``apply_decision``.

**Values.** A node's value is the expected change of blue's score from that position to the
end: the rules never read the score, so positions that differ only in the score share an entry,
and the expected final score is ``score + value``.

**The table.** An open-addressing hash table over a 64-bit hash of the position's full key,
stored whole beside it and compared word by word on every hit, so a hash collision can never
return another position's value. A key is, in 64-bit words: each unit's strength (its float64
bits; 0 once off the map), four units' ``hex + 1``, ``done`` and ``skipped`` flags a word, the
phases complete and the faction on move, and two bits of owner a city, 32 cities a word (the unit
on move follows from these). An entry costs ``8 * (words + 3)`` bytes (key, hash, two bounds).
The memory bound is ``memory_mb``: the largest power-of-two capacity whose entries fit in it. A
table starts at ``FIRST_CAPACITY`` entries and grows fourfold (the search stops, the entries are
rehashed, the search resumes with them) whenever half full, up to the bound. A probe looks at 32
slots from the hash's home; when none is free or the same position, the home slot's entry is
overwritten (counted in ``evictions``): the table then acts as a cache, and every bound it
returns is still true, the search just repeats work. A full table never makes a result inexact.

**Bounds, never a wrong number.** Every node answers bounds ``[low, high]`` on its value, exact
when they are equal, and the table keeps them as bounds. The rules give every position static
bounds on what the score can still change (``static_bounds``: the damage each side's shooters can
still reach, by their phases left and their distance to a target, and the city points of the
phase ends left, by who can reach each city in time; a test checks them against every line of
play of tiny boards). **Pruning**: the search is alpha-beta over these bounds. A position whose
static bounds lie outside its window answers them unsearched, a maximising node whose ``low``
reaches ``beta`` stops (a minimising one whose ``high`` falls to ``alpha``), and a rule's node
with several outcomes cuts as Ballard's Star1 does: it stops once the outcomes searched and the
static bounds of the rest put its mean outside the window, and each outcome gets the window
in which it decides that. Shots are tried first. The table is asked before the static bounds
are computed: four in five nodes are positions met before, and a settled one then costs only
its key. With a node or time budget, a position reached
after the budget is spent answers its static bounds too, and the bounds propagate up (max, or
min, of the lows and of the highs; the mean of each at a rule's node). A spent budget is said
(``Solution.exact`` False, ``value`` None) and gives ``[low, high]``, which holds the exact value.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.rules import (BLUE, CLOCK_FACTION, CLOCK_ON_MOVE, CLOCK_PHASES, DAMAGE_SCALE, FIREPOWER,
                                      FIRE_RANGE, INEFFECTIVE_BELOW,
                                      NUM_ACTIONS_RING1, RED, SKIP, TERRAIN_DAMAGE, apply_decision)
from atlatl_marl.engine.state import GameDynamic, copy_dynamic

from ..base import SeededPolicy
from .actions import PASS, apply_faction_action, faction_actions
from .chance import RULES, opponent_outcomes

#: The opponent ``optimal``: both factions optimise (the minimax value).
OPTIMAL = -2
#: The opponents the solver plays against, by name: rules whose only chance is a uniform draw
#: among fire targets, and ``optimal``.
OPPONENTS = {**RULES, "optimal": OPTIMAL}
#: Slots a probe looks at before it overwrites the home slot.
PROBES = 32
#: ``stats`` entries.
NODES, STORED, EVICTIONS, HITS, CUT, DEEPEST, PRUNED = range(7)
DEFAULT_MEMORY_MB = 256
#: A new table's capacity; it grows fourfold whenever half full, up to the memory bound.
FIRST_CAPACITY = 1 << 14

_M0 = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)
_ONE = np.uint64(1)


class _Watch(threading.Thread):
    """Ends a solve (sets ``cut``) once ``wall`` seconds or ``cpu`` seconds of this process's CPU
    time have passed; the kernel reads ``cut`` at every node, and runs without the GIL."""

    def __init__(self, cut: np.ndarray, wall: float | None, cpu: float | None):
        super().__init__(daemon=True)
        self.cut, self.wall, self.cpu = cut, wall, cpu
        self.done = threading.Event()
        self.spent = False
        self.wall_start, self.cpu_start = time.perf_counter(), time.process_time()

    def over(self) -> bool:
        return (self.wall is not None and time.perf_counter() - self.wall_start >= self.wall) or \
            (self.cpu is not None and time.process_time() - self.cpu_start >= self.cpu)

    def run(self) -> None:
        while not self.over():
            if self.done.wait(0.005):
                return
        self.spent = True
        self.cut[0] = True


class Table(NamedTuple):
    """The transposition table (see the module docstring)."""

    keys: np.ndarray  # uint64 (capacity, words)
    hashes: np.ndarray  # uint64 (capacity,): 0 for an empty slot
    values: np.ndarray  # float64 (capacity, 2): bounds [low, high] on the value to go (equal: exact)
    stats: np.ndarray  # int64 (7,): NODES, STORED, EVICTIONS, HITS, CUT, DEEPEST, PRUNED


class Stack(NamedTuple):
    """One position a search depth, and each depth's work rows."""

    strength: np.ndarray  # float64 (depth, units)
    strength_bits: np.ndarray  # uint64 (depth, units): the same memory
    hex: np.ndarray  # int32 (depth, units)
    alive: np.ndarray  # bool (depth, units)
    done: np.ndarray
    skipped: np.ndarray
    occupant: np.ndarray  # int32 (depth, hexes)
    city_owner: np.ndarray  # int8 (depth, hexes)
    clock: np.ndarray  # int64 (depth, 3)
    score: np.ndarray  # float64 (depth, 1)
    codes: np.ndarray  # int64 (depth, units * actions + 1)
    key: np.ndarray  # uint64 (depth, words)


class Budget(NamedTuple):
    """A solve's budget. The kernels run without the GIL, so a watching thread ends a timed solve
    by setting ``cut`` (read at every node); numba has no clock of its own to look at."""

    limits: np.ndarray  # float64 (2,): the most nodes, the most stored entries before growing (inf: none)
    cut: np.ndarray  # bool (1,): the budget is spent, or the table is to grow
    grow: np.ndarray  # bool (1,): the search stopped for the table to grow


def key_words(units: int, cities: int) -> int:
    """How many 64-bit words a position's key takes."""
    return units + (units + 3) // 4 + 1 + (cities + 31) // 32


def entry_bytes(units: int, cities: int) -> int:
    return 8 * (key_words(units, cities) + 3)


def largest_capacity(units: int, cities: int, memory_mb: float) -> int:
    """The largest power-of-two capacity whose entries fit in ``memory_mb`` mebibytes."""
    most = int(memory_mb * 2 ** 20) // entry_bytes(units, cities)
    if most < 1024:
        raise ValueError(f"memory_mb={memory_mb} holds fewer than 1024 positions of this game")
    return 1 << (most.bit_length() - 1)


def new_table(units: int, cities: int, capacity: int) -> Table:
    words = key_words(units, cities)
    return Table(np.zeros((capacity, words), np.uint64), np.zeros(capacity, np.uint64), np.zeros((capacity, 2)),
                 np.zeros(7, np.int64))


@kernel(allocates=False)
def rehash(old, new):
    """Every entry of ``old`` into the larger ``new``; its counters carried over."""
    for i in range(old.stats.shape[0]):
        new.stats[i] = old.stats[i]
    new.stats[STORED] = 0
    for slot in range(old.hashes.shape[0]):
        if old.hashes[slot] != 0:
            _store(new, old.keys[slot], old.hashes[slot], old.values[slot, 0], old.values[slot, 1])


def new_stack(depth: int, units: int, hexes: int, num_actions: int, words: int) -> Stack:
    strength = np.zeros((depth, units))
    return Stack(strength, strength.view(np.uint64), np.zeros((depth, units), np.int32),
                 np.zeros((depth, units), np.bool_), np.zeros((depth, units), np.bool_),
                 np.zeros((depth, units), np.bool_), np.zeros((depth, hexes), np.int32),
                 np.zeros((depth, hexes), np.int8), np.zeros((depth, 3), np.int64), np.zeros((depth, 1)),
                 np.zeros((depth, units * num_actions + 1), np.int64), np.zeros((depth, words), np.uint64))


@kernel(allocates=False)  # its views go only to kernels that count no references either
def _level(stack, d):
    return GameDynamic(stack.strength[d], stack.hex[d], stack.alive[d], stack.done[d], stack.skipped[d],
                       stack.occupant[d], stack.city_owner[d], stack.clock[d], stack.score[d])


@kernel(allocates=False)
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@kernel(allocates=False)
def position_key(static, stack, d):
    """Write the key of depth ``d``'s position into ``stack.key[d]``; return its hash (never 0)."""
    key = stack.key[d]
    key[:] = 0
    units = static.unit_faction.shape[0]
    bits = stack.strength_bits[d]
    unit_hex, done, skipped = stack.hex[d], stack.done[d], stack.skipped[d]
    for u in range(units):
        if unit_hex[u] >= 0:
            key[u] = bits[u]
        packed = np.uint64((unit_hex[u] + 1) * 4 + done[u] * 2 + skipped[u])
        key[units + u // 4] |= packed << np.uint64(16 * (u % 4))
    w = units + (units + 3) // 4
    clock = stack.clock[d]
    key[w] = np.uint64(clock[CLOCK_PHASES] * 2 + clock[CLOCK_FACTION])
    owner = stack.city_owner[d]
    cities = static.city_hexes
    for c in range(cities.shape[0]):
        key[w + 1 + c // 32] |= np.uint64(owner[cities[c]] + 1) << np.uint64(2 * (c % 32))
    h = _M0
    for i in range(key.shape[0]):
        h = _mix(h ^ key[i])
    return h | _ONE


@kernel(allocates=False)
def _find(table, key, h):
    """The slot holding ``key`` (hash ``h``), or -1."""
    capacity = table.hashes.shape[0]
    home = np.int64(h & np.uint64(capacity - 1))
    for p in range(PROBES):
        slot = (home + p) & (capacity - 1)
        stored = table.hashes[slot]
        if stored == 0:
            return -1
        if stored == h:
            same = True
            for i in range(key.shape[0]):
                if table.keys[slot, i] != key[i]:
                    same = False
                    break
            if same:
                return slot
    return -1


@kernel(allocates=False)
def _store(table, key, h, low, high):
    capacity = table.hashes.shape[0]
    home = np.int64(h & np.uint64(capacity - 1))
    target = home
    for p in range(PROBES):
        slot = (home + p) & (capacity - 1)
        if table.hashes[slot] == 0:
            target = slot
            break
        if p == PROBES - 1:
            table.stats[EVICTIONS] += 1
    for i in range(key.shape[0]):
        table.keys[target, i] = key[i]
    table.hashes[target] = h
    table.values[target, 0] = low
    table.values[target, 1] = high
    table.stats[STORED] += 1


#: Each unit type's largest terrain damage multiplier, over every terrain.
_LARGEST_TERRAIN_DAMAGE = TERRAIN_DAMAGE.max(axis=1)
#: Room for the float rounding of the bounds' own sums: a bound is loosened by this much per
#: point of its size, so that no rounding can make it cut a position off wrongly.
_BOUND_SLACK = 1e-12


@kernel(allocates=False)
def phases_of(first, left, parity):
    """How many of the phases ``first .. left - 1`` (0: this one) have the parity ``parity``
    (0: the faction on move now, 1: the other)."""
    if first >= left:
        return 0
    return max(0, (left - parity + 1) // 2) - max(0, (first - parity + 1) // 2)


@kernel(allocates=False)
def first_phase_within(reach_now, gap, ring):
    """The first phase (0: this one) by whose start a distance of ``gap`` (the grid's centre
    distance, a neighbour 1 apart) can have closed to ``reach_now`` or less, one side's move of
    at most ``ring`` hexes a phase. (``_BOUND_SLACK`` keeps a rounded square root from counting
    a phase too many.)"""
    if gap <= reach_now:
        return 0
    return int(math.ceil((gap - reach_now) / ring - _BOUND_SLACK * (1.0 + gap)))


@kernel(allocates=False)
def damage_reach(static, dynamic, side, left, ring):
    """An upper bound on the damage still to be scored on ``side``'s units, in the ``left``
    phases left (this one included).

    From the fire rule: a shot takes ``fire_damage`` off its target, at most its shooter's
    strength (which never grows) times the firepower and terrain tables' largest entries for the
    pair; a unit dropping below ``INEFFECTIVE_BELOW`` leaves the map and what was left of it is
    scored with the shot (less than ``INEFFECTIVE_BELOW``), at most once a unit. So a unit of
    strength ``s`` whose largest possible hit is ``hit`` gives at most
    ``s + max(0, hit - min(INEFFECTIVE_BELOW, s))`` in all, and ``shots`` shots at most
    ``shots * hit`` plus one remainder a unit they kill. A shooter fires at most once in each of
    its faction's phases (in this one only if not yet done: a skipped unit is asked again once
    another acts), and only within its fire range: a pair of units ``gap`` hexes apart closes by
    at most ``ring`` hexes a phase (one of them moves, once), so a pair out of range now comes
    within range no sooner than ``first_phase_within`` says, and a target no shooter can reach
    in time scores nothing."""
    faction, kind, alive, strength = static.unit_faction, static.unit_type, dynamic.unit_alive, dynamic.unit_strength
    unit_hex, done, distance = dynamic.unit_hex, dynamic.unit_done, static.distance
    shooters_on_move = dynamic.clock[CLOCK_FACTION] != side
    parity = 0 if shooters_on_move else 1  # of the shooters' phases among those left
    units = faction.shape[0]
    total = 0.0
    largest = 0.0
    targets = 0
    shots = 0
    for a in range(units):
        if not alive[a]:
            continue
        if faction[a] == side:  # a target: its largest hit from a shooter that can reach it in time
            hit = 0.0
            for e in range(units):
                if alive[e] and faction[e] != side:
                    first = first_phase_within(FIRE_RANGE[kind[e]], distance[unit_hex[e], unit_hex[a]], ring)
                    if first == 0 and shooters_on_move and done[e]:
                        first = 1
                    if phases_of(first, left, parity) > 0:
                        hit = max(hit, strength[e] * FIREPOWER[kind[e], kind[a]])
            if hit > 0.0:
                targets += 1
                hit *= _LARGEST_TERRAIN_DAMAGE[kind[a]] * DAMAGE_SCALE
                largest = max(largest, hit)
                s = strength[a]
                total += s + max(0.0, hit - min(INEFFECTIVE_BELOW, s))
        else:  # a shooter: its phases from the first in which a target can be in range
            first = left
            for u in range(units):
                if alive[u] and faction[u] == side:
                    first = min(first, first_phase_within(FIRE_RANGE[kind[a]], distance[unit_hex[a], unit_hex[u]], ring))
            if first == 0 and shooters_on_move and done[a]:
                first = 1
            shots += phases_of(first, left, parity)
    return min(total, shots * largest + min(shots, targets) * INEFFECTIVE_BELOW)


@kernel(allocates=False)
def city_reach(static, dynamic, left, ring):
    """Bounds ``(low, high)`` on the city points of the ``left`` phase ends left.

    A city changes hands only at a phase end with a unit on it (``update_city_owners``), so at
    each phase end its owner is its owner now, or a faction with a unit that can have reached
    it by then: a unit ``gap`` hexes away needs ``ceil(gap / ring)`` of its faction's phases."""
    on_move = dynamic.clock[CLOCK_FACTION]
    faction, alive, unit_hex, done, distance = static.unit_faction, dynamic.unit_alive, dynamic.unit_hex, \
        dynamic.unit_done, static.distance
    each = static.city_score_each
    low = 0.0
    high = 0.0
    for h in static.city_hexes:
        owner = dynamic.city_owner[h]
        now = each if owner == BLUE else (-each if owner == RED else 0.0)
        first_blue = left
        first_red = left
        for u in range(faction.shape[0]):
            if not alive[u]:
                continue
            need = first_phase_within(0.0, distance[unit_hex[u], h], ring)
            if need == 0:
                at = 0
            elif faction[u] == on_move:  # its moves: this phase (if not done), then every other
                at = 2 * (need - 1) if not done[u] else 2 * need
            else:
                at = 2 * need - 1
            if faction[u] == BLUE:
                first_blue = min(first_blue, at)
            else:
                first_red = min(first_red, at)
        # the phase ends 0 .. left - 1: the owner now alone, then also blue from ``first_blue``
        # on and red from ``first_red`` on
        sooner = min(first_blue, first_red, left)
        later = min(max(first_blue, first_red), left)
        for k0, k1 in ((0, sooner), (sooner, later), (later, left)):
            if k1 <= k0:
                continue
            most = now
            least = now
            if k0 >= first_blue:
                most = max(most, each)
                least = min(least, each)
            if k0 >= first_red:
                most = max(most, -each)
                least = min(least, -each)
            high += most * (k1 - k0)
            low += least * (k1 - k0)
    return low, high


@kernel(allocates=False)
def static_bounds(static, dynamic):
    """Bounds ``(low, high)`` on how much blue's score can still change from ``dynamic``, from the
    rules alone: the damage each side can still score (``damage_reach``), weighted as the score
    weighs it, and the city points of the phase ends left (``city_reach``)."""
    left = static.max_phases - dynamic.clock[CLOCK_PHASES]  # this phase included
    ring = 1 if static.num_actions == NUM_ACTIONS_RING1 else 2
    red_loss = damage_reach(static, dynamic, RED, left, ring)
    blue_loss = damage_reach(static, dynamic, BLUE, left, ring)
    city_low, city_high = city_reach(static, dynamic, left, ring)
    penalty = static.loss_penalty
    low = min(0.0, penalty) * blue_loss + city_low
    high = red_loss + max(0.0, penalty) * blue_loss + city_high
    slack = _BOUND_SLACK * (1.0 + abs(low) + abs(high))
    return low - slack, high + slack


@kernel(allocates=False)
def fire_first(static, dynamic, codes, count):
    """Reorder the first ``count`` faction-level ``codes`` so that the shots come first (in their
    order, then the rest in theirs): a shot scores at once, so trying them first finds a good
    value early and gives the window more to cut with. The order changes no value."""
    num_actions = static.num_actions
    placed = 0
    for i in range(count):
        code = codes[i]
        if code == PASS:
            continue
        unit = code // num_actions
        there = static.action_hexes[dynamic.unit_hex[unit], code % num_actions - 1]
        if there >= 0 and dynamic.occupant[there] >= 0:
            for j in range(i, placed, -1):
                codes[j] = codes[j - 1]
            codes[placed] = code
            placed += 1


@kernel(allocates=False)
def _over_budget(table, budget):
    if budget.cut[0]:
        return True
    if table.stats[NODES] >= budget.limits[0]:
        budget.cut[0] = True
    elif table.stats[STORED] >= budget.limits[1]:  # half full and allowed to grow: grow first
        budget.cut[0] = True
        budget.grow[0] = True
    return budget.cut[0]


class Frames(NamedTuple):
    """What the search keeps of each depth's node while it visits the node's children."""

    low: np.ndarray  # float64 (depth,): the bounds so far
    high: np.ndarray
    alpha: np.ndarray  # float64 (depth,): the window
    beta: np.ndarray
    known_low: np.ndarray  # float64 (depth,): the table's bounds on entering
    known_high: np.ndarray
    static_low: np.ndarray  # float64 (depth,): the rules' static bounds on the node's value
    static_high: np.ndarray
    delta: np.ndarray  # float64 (depth,): the score the current child's decision made
    child: np.ndarray  # int64 (depth,): the current child
    count: np.ndarray  # int64 (depth,): how many children
    slot: np.ndarray  # int64 (depth,): the node's table slot, -1: none yet
    node: np.ndarray  # int64 (depth,): RULE, MAX or MIN
    hash: np.ndarray  # uint64 (depth,)


def new_frames(depth: int) -> Frames:
    return Frames(*(np.zeros(depth) for _ in range(9)), *(np.zeros(depth, np.int64) for _ in range(4)),
                  np.zeros(depth, np.uint64))


RULE, MAX, MIN = 0, 1, 2
_ENTER, _RETURN, _NEXT = 0, 1, 2


@kernel(allocates=False)
def solve_root(static, stack, frames, alpha, beta, me, kind, table, budget, rng, outcomes, mask, scratch):
    """``(low, high)``, bounds on the value to go (blue's side) of the position at depth 0 of
    ``stack``, with the faction ``me`` optimising and the other playing rule ``kind`` (or
    optimising, ``OPTIMAL``); exact when ``low == high``.

    A depth-first search with an explicit stack (numba's cache cannot keep a recursive kernel).
    ``(alpha, beta)`` is the window of values that matter (alpha-beta): a position whose static
    bounds miss the window answers them; a maximising node whose ``low`` reaches ``beta`` stops
    and answers ``[low, its static high]``, a minimising one whose ``high`` falls to ``alpha``
    answers ``[its static low, high]``; a rule's node of ``n`` outcomes passes outcome ``k`` the
    window ``n * alpha - (the highs so far) - (n - k - 1) * static high`` (and so for ``beta``)
    and stops when its mean is sure to miss its window (Star1). All answers are bounds, the
    table keeps them as such, and no window makes a bound wrong.
    """
    depth = stack.clock.shape[0]
    stats = table.stats
    d = 0
    frames.alpha[0] = alpha
    frames.beta[0] = beta
    step = _ENTER
    rlo = 0.0
    rhi = 0.0
    while True:
        if step == _ENTER:
            dyn = _level(stack, d)
            if dyn.clock[CLOCK_ON_MOVE] < 0:
                rlo = 0.0
                rhi = 0.0
                step = _RETURN
                continue
            if d + 1 >= depth or _over_budget(table, budget):
                stats[CUT] += 1
                rlo, rhi = static_bounds(static, dyn)
                step = _RETURN
                continue
            h = position_key(static, stack, d)
            slot = _find(table, stack.key[d], h)
            if slot >= 0:  # the table's bounds lie within the static ones (they were met on storing)
                known_low = table.values[slot, 0]
                known_high = table.values[slot, 1]
                if known_low == known_high or known_low >= frames.beta[d] or known_high <= frames.alpha[d]:
                    stats[NODES] += 1
                    stats[HITS] += 1
                    rlo = known_low
                    rhi = known_high
                    step = _RETURN
                    continue
            static_low, static_high = static_bounds(static, dyn)
            if static_high <= frames.alpha[d] or static_low >= frames.beta[d]:  # outside the window
                stats[PRUNED] += 1
                rlo = static_low
                rhi = static_high
                step = _RETURN
                continue
            stats[NODES] += 1
            if d > stats[DEEPEST]:
                stats[DEEPEST] = d
            known_low = static_low
            known_high = static_high
            if slot >= 0:
                stats[HITS] += 1
                known_low = max(known_low, table.values[slot, 0])
                known_high = min(known_high, table.values[slot, 1])
                frames.alpha[d] = max(frames.alpha[d], known_low)
                frames.beta[d] = min(frames.beta[d], known_high)
            frames.static_low[d] = static_low
            frames.static_high[d] = static_high
            frames.hash[d] = h
            frames.slot[d] = slot
            frames.known_low[d] = known_low
            frames.known_high[d] = known_high
            frames.child[d] = 0
            faction = dyn.clock[CLOCK_FACTION]
            if kind != OPTIMAL and faction != me:  # the rule decides: average its draws
                frames.node[d] = RULE
                frames.count[d] = opponent_outcomes(kind, static, dyn, rng, outcomes[d], scratch)
                frames.low[d] = 0.0
                frames.high[d] = 0.0
            else:
                frames.node[d] = MAX if faction == BLUE else MIN
                frames.count[d] = faction_actions(static, dyn, stack.codes[d], mask, scratch)
                fire_first(static, dyn, stack.codes[d], frames.count[d])
                start = -math.inf if faction == BLUE else math.inf
                frames.low[d] = start
                frames.high[d] = start
            step = _NEXT
            continue
        if step == _RETURN:
            if d == 0:
                return rlo, rhi
            d -= 1
            delta = frames.delta[d]
            k = frames.child[d]
            node = frames.node[d]
            more = k + 1 < frames.count[d]
            if node == RULE:
                frames.low[d] += delta + rlo
                frames.high[d] += delta + rhi
                if more:  # Star1: the outcomes left are within the static bounds
                    n = frames.count[d]
                    left = n - k - 1
                    low_at_most = frames.low[d] + left * frames.static_low[d]
                    high_at_most = frames.high[d] + left * frames.static_high[d]
                    if high_at_most <= n * frames.alpha[d] or low_at_most >= n * frames.beta[d]:
                        frames.low[d] = low_at_most
                        frames.high[d] = high_at_most
                        k = n
            elif node == MAX:
                frames.low[d] = max(frames.low[d], delta + rlo)
                frames.high[d] = max(frames.high[d], delta + rhi)
                if more and frames.low[d] >= frames.beta[d]:  # the rest could only raise it: bounds
                    frames.high[d] = max(frames.high[d], frames.static_high[d])
                    k = frames.count[d]
            else:
                frames.low[d] = min(frames.low[d], delta + rlo)
                frames.high[d] = min(frames.high[d], delta + rhi)
                if more and frames.high[d] <= frames.alpha[d]:
                    frames.low[d] = min(frames.low[d], frames.static_low[d])
                    k = frames.count[d]
            frames.child[d] = k + 1
            step = _NEXT
            continue
        # _NEXT: the node's next child, or its answer
        k = frames.child[d]
        node = frames.node[d]
        if k < frames.count[d]:
            dyn = _level(stack, d)
            child = _level(stack, d + 1)
            copy_dynamic(child, dyn)
            if node == RULE:
                apply_decision(outcomes[d, k], static, child, scratch)
            else:
                apply_faction_action(stack.codes[d, k], static, child, scratch)
            delta = child.score[0] - dyn.score[0]
            frames.delta[d] = delta
            if node == RULE:  # Star1's window: where this outcome decides the mean's side of the node's
                n = frames.count[d]
                left = n - k - 1
                frames.alpha[d + 1] = n * frames.alpha[d] - frames.high[d] - left * frames.static_high[d] - delta
                frames.beta[d + 1] = n * frames.beta[d] - frames.low[d] - left * frames.static_low[d] - delta
            elif node == MAX:
                frames.alpha[d + 1] = max(frames.alpha[d], frames.low[d]) - delta
                frames.beta[d + 1] = frames.beta[d] - delta
            else:
                frames.alpha[d + 1] = frames.alpha[d] - delta
                frames.beta[d + 1] = min(frames.beta[d], frames.high[d]) - delta
            d += 1
            step = _ENTER
            continue
        low = frames.low[d]
        high = frames.high[d]
        if node == RULE and frames.count[d] > 1:
            low /= frames.count[d]
            high /= frames.count[d]
        low = max(low, frames.known_low[d])  # both are bounds on the same value
        high = min(high, frames.known_high[d])
        slot = frames.slot[d]
        if slot >= 0:  # the children wrote deeper rows only: stack.key[d] is still this position's
            table.values[slot, 0] = low
            table.values[slot, 1] = high
        else:
            _store(table, stack.key[d], frames.hash[d], low, high)
        rlo = low
        rhi = high
        step = _RETURN


@kernel(allocates=False)
def solve_from(static, root, stack, frames, me, kind, table, budget, rng, outcomes, mask, scratch):
    """``solve_root`` of the position ``root``, the whole window."""
    copy_dynamic(_level(stack, 0), root)
    return solve_root(static, stack, frames, -math.inf, math.inf, me, kind, table, budget, rng, outcomes, mask,
                      scratch)


@kernel(allocates=False)
def action_values(static, root, stack, frames, me, kind, table, budget, rng, outcomes, mask, scratch, codes, low,
                  high):
    """Each faction-level action of the faction on move at ``root``: its code into ``codes`` and
    the expected final score after it (blue's side) as ``[low[k], high[k]]``; returns the count."""
    top = _level(stack, 0)
    copy_dynamic(top, root)
    n = faction_actions(static, top, codes, mask, scratch)
    for k in range(n):
        copy_dynamic(top, root)
        apply_faction_action(codes[k], static, top, scratch)
        score = top.score[0]
        lo, hi = solve_root(static, stack, frames, -math.inf, math.inf, me, kind, table, budget, rng, outcomes, mask,
                            scratch)
        low[k] = score + lo
        high[k] = score + hi
    return n


# -- Python faces ---------------------------------------------------------------------------------

@dataclass
class Solution:
    """What a solve found: the expected final score (blue's side), exact or as bounds."""

    value: float | None  # the exact expected final score; None when the budget cut the search
    low: float  # always holds the exact value: low <= value <= high
    high: float
    exact: bool
    seconds: float  # wall time
    cpu_seconds: float  # this process's CPU time over the solve (the machine's load left out)
    nodes: int  # positions expanded by this solve
    stored: int  # positions in the table (all solves of this solver)
    evictions: int  # entries overwritten because their probe window was full
    table_bytes: int  # the table's memory bound

    def __str__(self) -> str:
        if self.exact:
            return f"exact {self.value:+.4f} ({self.nodes:,} nodes, {self.seconds:.3f} s)"
        return f"not exact (budget spent): in [{self.low:+.4f}, {self.high:+.4f}] ({self.nodes:,} nodes)"


def _opponent_kind(opponent: str) -> int:
    if opponent not in OPPONENTS:
        raise ValueError(f"unknown opponent {opponent!r}; choose one of: {', '.join(OPPONENTS)}")
    return OPPONENTS[opponent]


class ExactSolver:
    """The exact solver of one game (``Game``) for the faction ``me`` against ``opponent``; its
    table persists between solves of the same game, so solving again from a later position of a
    solved game is a few lookups."""

    def __init__(self, game, me: int = BLUE, opponent: str = "pass-agg", memory_mb: float = DEFAULT_MEMORY_MB):
        self.game = game
        self.me = int(me)
        self.opponent = opponent
        self.kind = _opponent_kind(opponent)
        units, hexes, actions = game.num_units, game.grid.size, game.num_actions
        cities = int(game.city_hexes.shape[0])
        self.units, self.cities = units, cities
        self.capacity = largest_capacity(units, cities, memory_mb)
        self.table_bytes = self.capacity * entry_bytes(units, cities)  # the bound
        self.table = new_table(units, cities, min(self.capacity, FIRST_CAPACITY))
        # a faction-level decision acts with a unit or ends the phase; the rules' decisions
        # between two of them are at most a skip and an act per unit, re-asked after each act
        depth = game.max_phases * (units + 1) * (units + 2) + 4
        self.stack = new_stack(depth, units, hexes, actions, key_words(units, cities))
        self.outcomes = np.zeros((depth, actions), np.int64)
        self.frames = new_frames(depth)
        self.mask = np.zeros(actions, np.int8)
        self.scratch = np.zeros((2, hexes), np.int64)
        self.codes = np.zeros(units * actions + 1, np.int64)
        self.low = np.zeros(units * actions + 1)
        self.high = np.zeros(units * actions + 1)
        self.rng = np.random.default_rng(0)  # never drawn from: the rules draw only where the solver averages

    def clear(self) -> None:
        """Forget every position (a new game with other rules, the same shapes)."""
        self.table = new_table(self.units, self.cities, min(self.capacity, FIRST_CAPACITY))

    def _grow(self) -> None:
        """Four times the table (up to the bound), its entries rehashed: a table starts small
        because the memory it touches costs time, however sparsely (the system zeroes whole pages)."""
        bigger = new_table(self.units, self.cities, min(self.capacity, 4 * self.table.hashes.shape[0]))
        rehash(self.table, bigger)
        self.table = bigger

    def _run(self, fn, head, tail, seconds: float | None, nodes: int | None, cpu_seconds: float | None = None):
        """``fn(*head, table, budget, *tail)`` under a budget of ``seconds`` (wall), ``cpu_seconds``
        (this process's CPU time) and ``nodes``, the table grown (and the search run again, what
        it stored kept) whenever it is half full."""
        most = math.inf if nodes is None else float(int(self.table.stats[NODES]) + nodes)
        budget = Budget(np.array([most, math.inf]), np.zeros(1, np.bool_), np.zeros(1, np.bool_))
        watch = _Watch(budget.cut, seconds, cpu_seconds) if seconds is not None or cpu_seconds is not None else None
        if watch is not None:
            watch.start()
        try:
            with np.errstate(over="ignore"):  # interpreted, the hash's multiplications wrap as numba's do
                while True:
                    size = self.table.hashes.shape[0]
                    budget.limits[1] = size // 2 if size < self.capacity else math.inf
                    result = fn(*head, self.table, budget, *tail)
                    if not budget.grow[0]:
                        return result
                    budget.grow[0] = False
                    if watch is None or not watch.spent:
                        budget.cut[0] = False
                    self._grow()
        finally:
            if watch is not None:
                watch.done.set()
                watch.join()

    def solve(self, state: GameState, seconds: float | None = None, nodes: int | None = None,
              cpu_seconds: float | None = None) -> Solution:
        """The expected final score from ``state`` (blue's side) under optimal play of ``me``."""
        stats = self.table.stats
        nodes_before = int(stats[NODES])
        start = time.perf_counter()
        cpu_start = time.process_time()
        low, high = self._run(solve_from, (self.game.static, state.dynamic, self.stack, self.frames, self.me,
                                           self.kind), (self.rng, self.outcomes, self.mask, self.scratch), seconds, nodes,
                              cpu_seconds)
        exact = low == high
        seconds_taken = time.perf_counter() - start
        cpu_taken = time.process_time() - cpu_start
        stats = self.table.stats  # the table may have grown
        score = state.score
        return Solution(score + low if exact else None, score + low, score + high, bool(exact), seconds_taken, cpu_taken,
                        int(stats[NODES]) - nodes_before, int(stats[STORED]), int(stats[EVICTIONS]), self.table_bytes)

    def action_values(self, state: GameState, seconds: float | None = None, nodes: int | None = None):
        """The faction-level actions at ``state`` and the expected final score after each:
        ``[(code, low, high, exact), ...]`` (``policies.search`` codes: ``PASS`` or
        ``unit * num_actions + action``)."""
        n = self._run(action_values, (self.game.static, state.dynamic, self.stack, self.frames, self.me, self.kind),
                      (self.rng, self.outcomes, self.mask, self.scratch, self.codes, self.low, self.high), seconds,
                      nodes)
        return [(int(self.codes[k]), float(self.low[k]), float(self.high[k]), bool(self.low[k] == self.high[k]))
                for k in range(n)]

    def best_code(self, state: GameState, seconds: float | None = None) -> tuple[int, bool]:
        """The best faction-level action for the faction on move (the first on ties) and whether
        its choice is exact; with a spent budget, the best by the middle of its bounds."""
        values = self.action_values(state, seconds=seconds)
        side = 1.0 if state.faction_on_move == BLUE else -1.0
        best, best_value, exact = PASS, -math.inf, True
        for code, low, high, ex in values:
            v = side * (low if ex else (low + high) / 2)
            exact = exact and ex
            if v > best_value:
                best, best_value = code, v
        return best, exact


def same_static(a, b) -> bool:
    """Whether two games' static tuples hold the same rules (the solver's positions then mean the same)."""
    return all(np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a, b))


def same_shapes(a, b) -> bool:
    """Whether a solver's arrays for game ``a`` fit game ``b``."""
    return (a.num_units, a.grid.size, a.max_phases, a.num_actions, a.city_hexes.shape) == \
        (b.num_units, b.grid.size, b.max_phases, b.num_actions, b.city_hexes.shape)


def solve(state: GameState, opponent: str = "pass-agg", me: int = BLUE, memory_mb: float = DEFAULT_MEMORY_MB,
          seconds: float | None = None, nodes: int | None = None, cpu_seconds: float | None = None) -> Solution:
    """Blue's exact expected final score from ``state`` with faction ``me`` playing its best
    response to ``opponent`` (``pass-agg``, ``shootback``, ``passive``), or the minimax value
    (``opponent="optimal"``). With ``seconds`` (wall), ``cpu_seconds`` or ``nodes``, a spent budget
    gives bounds."""
    return ExactSolver(state.game, me, opponent, memory_mb).solve(state, seconds=seconds, nodes=nodes,
                                                                  cpu_seconds=cpu_seconds)


def code_to_action(code: int, state: GameState) -> int:
    """The unit-level decision that plays the faction-level action ``code`` at ``state``: skip
    the units before its unit (and every unit for a pass), then act with it."""
    if code == PASS:
        return SKIP
    unit, action = divmod(code, state.game.num_actions)
    return SKIP if state.unit_on_move < unit else action


class BestResponse(SeededPolicy):
    """``best-response:opponent=NAME,memory=MB,seconds=S``: plays the solver's optimal move for
    the faction on move, against ``opponent``'s rule (or optimal play)."""

    fast_kind = None

    def __init__(self, opponent: str = "pass-agg", memory: float = DEFAULT_MEMORY_MB, seconds: float | None = None,
                 seed=None):
        super().__init__(seed)
        _opponent_kind(opponent)
        self.opponent = opponent
        self.memory_mb = float(memory)
        self.seconds = None if seconds is None else float(seconds)
        self.name = f"best-response:opponent={opponent}"
        self._solver: ExactSolver | None = None
        self.inexact_decisions = 0  # decisions taken on bounds (a spent budget)

    def solver_for(self, state: GameState) -> ExactSolver:
        """The solver of this state's game: the last one, table and all, when the game's static
        part is the same (another board of the same map and roster shares its positions), its
        arrays with an empty table when only the shapes agree, else a new one."""
        me, solver = state.faction_on_move, self._solver
        if solver is not None and solver.me == me:
            if solver.game is state.game or same_static(solver.game.static, state.game.static):
                solver.game = state.game
                return solver
            if same_shapes(solver.game, state.game):
                solver.game = state.game
                solver.clear()
                return solver
        solver = self._solver = ExactSolver(state.game, me, self.opponent, self.memory_mb)
        return solver

    def act(self, state: GameState) -> int:
        solver = self.solver_for(state)
        code, exact = solver.best_code(state, seconds=self.seconds)
        if not exact:
            self.inexact_decisions += 1
        return code_to_action(code, state)


__all__ = ["BestResponse", "ExactSolver", "Solution", "solve", "code_to_action", "OPPONENTS", "key_words",
           "entry_bytes", "static_bounds", "solve_root"]
