"""Whole games played inside one compiled kernel, for the built-in policies.

The per-decision path (:func:`atlatl_marl.play.play_game`) asks Python policy objects for
each action. When both policies are built-in (Pass-Agg, ``random``, ``random-uniform``: they
carry a ``fast_kind``) and numba is installed, a game is instead played start to finish by
:func:`play_loop`, calling the *same* rule and policy kernels without returning to Python, and
:func:`play_range` plays a whole range of a run's games in one call. Both paths draw from the
game's one generator in the same order, so they give identical games for the same seed (a test
plays both). Where the time goes, and the figures: ``docs/speed.md``.
"""

from __future__ import annotations

import numpy as np

from ._jit import COMPILED, kernel
from .rules import (CLEAR, CLOCK_FACTION, CLOCK_ON_MOVE, DID_ILLEGAL, INFANTRY, NEUTRAL, NUM_ACTIONS_RING1,
                    PARAM_NUM_ACTIONS, URBAN, advance, apply_decision, grid_of, update_city_owners)
from .scenario import PAPER_CITY_SCORE, PAPER_LOSS_PENALTY, draw_generated
from policies.pass_agg import pass_agg_decision
from policies.random_actor import random_actor_decision, random_uniform_decision

PASS_AGG, RANDOM, RANDOM_UNIFORM = 0, 1, 2

# --- The game's generator, inside the compiled loop ------------------------------------------
#
# Game i of a run seeded S draws from numpy's ``default_rng([S, i])``: a PCG64 bit generator
# seeded through a SeedSequence, drawn by ``Generator.integers``. Creating that object costs
# about 15 us and handing it to a compiled kernel another 11 us, a third of an L=5 game, so
# the compiled loop re-implements the three published algorithms on a small uint64 array and
# seeds each game itself. The draws are bit-identical to numpy's (tests compare them).

U64 = np.uint64
MASK32 = U64(0xFFFFFFFF)
MASK64 = U64(0xFFFFFFFFFFFFFFFF)
# SeedSequence (numpy.random.SeedSequence, after O'Neill's seed_seq_fe): pool of 4 words.
SEED_POOL_SIZE = 4
SEED_INIT_A, SEED_MULT_A = U64(0x43B0D7E5), U64(0x931E8875)
SEED_INIT_B, SEED_MULT_B = U64(0x8B51F9DD), U64(0x58F38DED)
SEED_MIX_MULT_L, SEED_MIX_MULT_R = U64(0xCA01F9DD), U64(0x4973F715)
SEED_XSHIFT = U64(16)
# PCG64 (XSL-RR output of a 128-bit LCG), 128-bit numbers as (high, low) uint64 halves.
PCG_MULT_HIGH, PCG_MULT_LOW = U64(2549297995355413924), U64(4865540595714422341)
# Layout of a stream's state array.
STREAM_STATE_HIGH, STREAM_STATE_LOW, STREAM_INC_HIGH, STREAM_INC_LOW = 0, 1, 2, 3
STREAM_HAS_UINT32, STREAM_UINT32 = 4, 5  # PCG64 hands out a 64-bit draw as two 32-bit halves
STREAM_POOL = 6  # SeedSequence's pool while seeding
STREAM_SIZE = STREAM_POOL + SEED_POOL_SIZE
#: Room for a run seed's 32-bit words plus the game index's (two words) in an entropy array.
MAX_ENTROPY_WORDS = 16


@kernel(allocates=False)
def _mul_high(a, b):
    """High 64 bits of the 128-bit product of two uint64 (schoolbook, 32-bit halves)."""
    a_lo, a_hi = a & MASK32, a >> U64(32)
    b_lo, b_hi = b & MASK32, b >> U64(32)
    lo_lo = a_lo * b_lo
    hi_lo = a_hi * b_lo
    lo_hi = a_lo * b_hi
    middle = (lo_lo >> U64(32)) + (hi_lo & MASK32) + (lo_hi & MASK32)
    return a_hi * b_hi + (hi_lo >> U64(32)) + (lo_hi >> U64(32)) + (middle >> U64(32))


@kernel(allocates=False)
def _pcg_step(state):
    """state = state * multiplier + increment (mod 2**128)."""
    s_hi, s_lo = state[STREAM_STATE_HIGH], state[STREAM_STATE_LOW]
    lo = s_lo * PCG_MULT_LOW
    hi = _mul_high(s_lo, PCG_MULT_LOW) + s_hi * PCG_MULT_LOW + s_lo * PCG_MULT_HIGH
    new_lo = lo + state[STREAM_INC_LOW]
    carry = U64(1) if new_lo < lo else U64(0)
    state[STREAM_STATE_HIGH] = hi + state[STREAM_INC_HIGH] + carry
    state[STREAM_STATE_LOW] = new_lo


@kernel(allocates=False)
def stream_next64(state):
    """PCG64's next 64-bit output: step, then xor the halves and rotate by the top 6 bits."""
    _pcg_step(state)
    hi = state[STREAM_STATE_HIGH]
    value = hi ^ state[STREAM_STATE_LOW]
    rot = hi >> U64(58)
    return (value >> rot) | (value << ((U64(64) - rot) & U64(63)))


@kernel(allocates=False)
def stream_next32(state):
    """PCG64's next 32-bit output: the low half of a fresh 64-bit draw, then its high half."""
    if state[STREAM_HAS_UINT32] != 0:
        state[STREAM_HAS_UINT32] = 0
        return state[STREAM_UINT32]
    value = stream_next64(state)
    state[STREAM_HAS_UINT32] = 1
    state[STREAM_UINT32] = value >> U64(32)
    return value & MASK32


@kernel(allocates=False)
def stream_integers(state, low, high):
    """``Generator.integers(low, high)`` (int64, high excluded): Lemire's bounded draw, 32-bit
    draws when the span fits in 32 bits, rejecting the biased leftovers as numpy does."""
    span = U64(high - 1 - low)  # numpy's "rng": the largest offset
    if span == U64(0):
        return low
    if span <= MASK32:
        if span == MASK32:
            return low + np.int64(stream_next32(state))
        bound = span + U64(1)
        m = stream_next32(state) * bound
        leftover = m & MASK32
        if leftover < bound:
            threshold = (MASK32 - span) % bound
            while leftover < threshold:
                m = stream_next32(state) * bound
                leftover = m & MASK32
        return low + np.int64(m >> U64(32))
    if span == MASK64:
        return low + np.int64(stream_next64(state))
    bound = span + U64(1)
    x = stream_next64(state)
    leftover = x * bound
    if leftover < bound:
        threshold = (MASK64 - span) % bound
        while leftover < threshold:
            x = stream_next64(state)
            leftover = x * bound
    return low + np.int64(_mul_high(x, bound))


@kernel(allocates=False)
def _seed_hashmix(value, hash_const):
    value = (value ^ hash_const) & MASK32
    hash_const = (hash_const * SEED_MULT_A) & MASK32
    value = (value * hash_const) & MASK32
    return value ^ (value >> SEED_XSHIFT), hash_const


@kernel(allocates=False)
def _seed_mix(x, y):
    result = (SEED_MIX_MULT_L * x - SEED_MIX_MULT_R * y) & MASK32
    return result ^ (result >> SEED_XSHIFT)


@kernel(allocates=False)
def stream_seed(state, entropy, n_words):
    """Seed ``state`` as ``PCG64(SeedSequence(entropy words))`` does.

    SeedSequence hashes the 32-bit entropy words into its pool (mixing every pool word into
    every other) and hashes the pool out again as 8 words; PCG64 takes them as its initial
    state (first 128 bits) and stream (last 128 bits).
    """
    pool = state[STREAM_POOL:STREAM_POOL + SEED_POOL_SIZE]
    hash_const = SEED_INIT_A
    for i in range(SEED_POOL_SIZE):
        word = entropy[i] if i < n_words else U64(0)
        pool[i], hash_const = _seed_hashmix(word, hash_const)
    for i_src in range(SEED_POOL_SIZE):
        for i_dst in range(SEED_POOL_SIZE):
            if i_src != i_dst:
                hashed, hash_const = _seed_hashmix(pool[i_src], hash_const)
                pool[i_dst] = _seed_mix(pool[i_dst], hashed)
    for i_src in range(SEED_POOL_SIZE, n_words):
        for i_dst in range(SEED_POOL_SIZE):
            hashed, hash_const = _seed_hashmix(entropy[i_src], hash_const)
            pool[i_dst] = _seed_mix(pool[i_dst], hashed)
    # generate_state(4, uint64): 8 words of 32 bits, little-endian pairs.
    hash_const = SEED_INIT_B
    halves = state[STREAM_STATE_HIGH:STREAM_STATE_HIGH + 4]
    for i in range(2 * SEED_POOL_SIZE):
        value = (pool[i % SEED_POOL_SIZE] ^ hash_const) & MASK32
        hash_const = (hash_const * SEED_MULT_B) & MASK32
        value = (value * hash_const) & MASK32
        value ^= value >> SEED_XSHIFT
        if i % 2 == 0:
            halves[i // 2] = value
        else:
            halves[i // 2] |= value << U64(32)
    init_hi, init_lo, seq_hi, seq_lo = halves[0], halves[1], halves[2], halves[3]
    # pcg64 srandom: state 0, increment 2 * stream + 1, step, add the initial state, step.
    state[STREAM_INC_HIGH] = (seq_hi << U64(1)) | (seq_lo >> U64(63))
    state[STREAM_INC_LOW] = (seq_lo << U64(1)) | U64(1)
    state[STREAM_STATE_HIGH] = U64(0)
    state[STREAM_STATE_LOW] = U64(0)
    _pcg_step(state)
    low = state[STREAM_STATE_LOW] + init_lo
    carry = U64(1) if low < init_lo else U64(0)
    state[STREAM_STATE_HIGH] = state[STREAM_STATE_HIGH] + init_hi + carry
    state[STREAM_STATE_LOW] = low
    _pcg_step(state)
    state[STREAM_HAS_UINT32] = 0
    state[STREAM_UINT32] = 0



def entropy_words(seed: int) -> np.ndarray:
    """A run seed as SeedSequence's 32-bit entropy words (least significant first), with room
    for a game index's words after them (see :func:`set_game_index`)."""
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"a seed must be non-negative, got {seed}")
    words = []
    while True:
        words.append(seed & 0xFFFFFFFF)
        seed >>= 32
        if seed == 0:
            break
    if len(words) + 2 > MAX_ENTROPY_WORDS:
        raise ValueError("seed too large")
    out = np.zeros(MAX_ENTROPY_WORDS, np.uint64)
    out[:len(words)] = words
    return out, len(words)


@kernel(allocates=False)
def set_game_index(entropy, n_seed_words, index):
    """Append game ``index``'s 32-bit words to the run seed's; return the total word count."""
    entropy[n_seed_words] = U64(index) & MASK32
    if index >> 32 == 0:
        return n_seed_words + 1
    entropy[n_seed_words + 1] = U64(index) >> U64(32)
    return n_seed_words + 2


if COMPILED:  # pragma: no branch - the type exists only where kernels are compiled
    from numba.core import cgutils, types
    from numba.extending import intrinsic, make_attribute_wrapper, models, overload_method, register_model

    class GameStreamType(types.Type):
        """numba type of a game's generator in the compiled loop: a state array with
        ``integers(low, high)``, so every kernel that calls ``rng.integers`` takes it as it takes
        a numpy Generator."""

        def __init__(self):
            super().__init__(name="GameStream")

    game_stream_type = GameStreamType()

    @register_model(GameStreamType)
    class _GameStreamModel(models.StructModel):
        def __init__(self, dmm, fe_type):
            super().__init__(dmm, fe_type, [("state", types.Array(types.uint64, 1, "C"))])

    make_attribute_wrapper(GameStreamType, "state", "state")

    @intrinsic
    def as_stream(typingctx, state):
        """View a uint64 state array (``STREAM_SIZE`` long) as a game stream."""
        def codegen(context, builder, signature, args):
            stream = cgutils.create_struct_proxy(game_stream_type)(context, builder)
            stream.state = args[0]
            if context.enable_nrt:
                context.nrt.incref(builder, signature.args[0], args[0])
            return stream._getvalue()
        return game_stream_type(types.Array(types.uint64, 1, "C")), codegen

    @overload_method(GameStreamType, "integers")
    def _stream_integers_method(stream, low, high):
        def impl(stream, low, high):
            return stream_integers(stream.state, low, high)
        return impl
else:  # pragma: no cover
    def as_stream(state):
        raise RuntimeError("the game stream exists only where kernels are compiled")


@kernel(allocates=False)
def policy_decision(kind, static, dynamic, rng, memory, mask, scratch):
    """The built-in policy ``kind``'s action for the unit on move."""
    if kind == PASS_AGG:
        return pass_agg_decision(static, dynamic, rng, scratch)
    if kind == RANDOM:
        return random_actor_decision(static, dynamic, rng, mask, scratch)
    return random_uniform_decision(static, dynamic, rng, memory, mask, scratch)


@kernel(allocates=False)
def play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch):
    """Decide and apply until the game is over; returns (blue's score, decisions taken).

    Returns -1 decisions when a policy chose an illegal action (a bug: raising here would
    need the reference counting this loop is compiled without).
    """
    clock, score = dynamic[7], dynamic[8]
    decisions = 0
    while clock[CLOCK_ON_MOVE] >= 0:
        faction = clock[CLOCK_FACTION]
        kind = blue_kind if faction == 0 else red_kind
        action = policy_decision(kind, static, dynamic, rng, memory[faction], mask, scratch)
        if apply_decision(action, static, dynamic, scratch)[0] == DID_ILLEGAL:
            return score[0], -1
        decisions += 1
    return score[0], decisions


@kernel
def play_to_end(static, dynamic, rng, blue_kind, red_kind):
    """Play the state ``dynamic`` to the end; returns (blue's score, decisions taken)."""
    scratch = np.empty((2, static[0].shape[0]), np.int64)
    mask = np.empty(int(static[7][PARAM_NUM_ACTIONS]), np.int8)
    memory = np.full((2, 2), -1, np.int64)  # random-uniform's turn memory, one row a faction
    result = play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch)
    if result[1] < 0:
        raise ValueError("a built-in policy chose an illegal action")
    return result


@kernel
def play_generated_game(size, rng, blue_kind, red_kind, neighbours, action_hexes, distance):
    """Draw one of the paper's L x L scenarios from ``rng`` and play it to the end."""
    n_hexes = size * size
    unit_hex = np.empty(2 * size, np.int64)
    unit_faction = np.empty(2 * size, np.int64)
    zone = np.empty(n_hexes, np.int64)
    n, city, _ = draw_generated(size, rng, unit_hex, unit_faction, zone)
    terrain = np.full(n_hexes, CLEAR, np.int8)
    terrain[city] = URBAN
    city_hexes = np.full(1, city, np.int32)
    params = np.array([4.0 * size, PAPER_CITY_SCORE, PAPER_LOSS_PENALTY, NUM_ACTIONS_RING1 * 1.0])
    static = (terrain, neighbours, action_hexes, distance, np.full(n, INFANTRY, np.int8),
              unit_faction[:n].astype(np.int8), city_hexes, params)
    occupant = np.full(n_hexes, -1, np.int32)
    for u in range(n):
        occupant[unit_hex[u]] = u
    city_owner = np.full(n_hexes, NEUTRAL, np.int8)
    dynamic = (np.full(n, 100.0), unit_hex[:n].astype(np.int32), np.ones(n, np.bool_), np.zeros(n, np.bool_),
               np.zeros(n, np.bool_), occupant, city_owner, np.array([0, 0, -1], np.int64), np.zeros(1))
    update_city_owners(static, dynamic)
    advance(static, dynamic)
    return play_to_end(static, dynamic, rng, blue_kind, red_kind)


@kernel(allocates=False)
def _copy_into(target, source):
    for i in range(source.shape[0]):
        target[i] = source[i]


@kernel(allocates=False)
def reset_dynamic(dynamic, initial):
    """Copy the state ``initial`` into ``dynamic`` (same shapes), array by array."""
    _copy_into(dynamic[0], initial[0])
    _copy_into(dynamic[1], initial[1])
    _copy_into(dynamic[2], initial[2])
    _copy_into(dynamic[3], initial[3])
    _copy_into(dynamic[4], initial[4])
    _copy_into(dynamic[5], initial[5])
    _copy_into(dynamic[6], initial[6])
    _copy_into(dynamic[7], initial[7])
    _copy_into(dynamic[8], initial[8])


@kernel
def play_generated_games(size, blue_kind, red_kind, entropy, n_seed_words, start, scores, decisions,
                         neighbours, action_hexes, distance):
    """Games ``start, start+1, ...`` of a run on generated L x L boards, each seeded as
    ``default_rng([seed, i])`` (``entropy`` holds the seed's words); scores and decision
    counts into the two arrays."""
    state = np.empty(STREAM_SIZE, np.uint64)
    rng = as_stream(state)
    for k in range(scores.shape[0]):
        stream_seed(state, entropy, set_game_index(entropy, n_seed_words, start + k))
        scores[k], decisions[k] = play_generated_game(size, rng, blue_kind, red_kind, neighbours, action_hexes,
                                                      distance)


@kernel
def play_fixed_games(static, initial, blue_kind, red_kind, entropy, n_seed_words, start, scores, decisions):
    """Like :func:`play_generated_games`, every game from the state ``initial`` of one scenario."""
    state = np.empty(STREAM_SIZE, np.uint64)
    rng = as_stream(state)
    dynamic = (initial[0].copy(), initial[1].copy(), initial[2].copy(), initial[3].copy(), initial[4].copy(),
               initial[5].copy(), initial[6].copy(), initial[7].copy(), initial[8].copy())
    scratch = np.empty((2, static[0].shape[0]), np.int64)
    mask = np.empty(int(static[7][PARAM_NUM_ACTIONS]), np.int8)
    memory = np.empty((2, 2), np.int64)
    for k in range(scores.shape[0]):
        stream_seed(state, entropy, set_game_index(entropy, n_seed_words, start + k))
        reset_dynamic(dynamic, initial)
        memory[:] = -1
        scores[k], decisions[k] = play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch)
        if decisions[k] < 0:
            raise ValueError("a built-in policy chose an illegal action")


def fast_kinds(blue, red):
    """(blue kind, red kind) when both policies run in the compiled loop, else None."""
    kinds = (getattr(blue, "fast_kind", None), getattr(red, "fast_kind", None))
    if not COMPILED or None in kinds:
        return None
    return kinds


def play_range(source, seed: int, start: int, stop: int, blue_kind: int, red_kind: int):
    """Games ``start..stop-1`` of a run seeded ``seed`` (``play.ScenarioSource``), all in one
    compiled call; returns (scores, decision counts). Game i draws exactly what
    ``default_rng([seed, i])`` would."""
    entropy, n_words = entropy_words(seed)
    scores = np.empty(stop - start)
    decisions = np.empty(stop - start, dtype=np.int64)
    if source.scenario is None:
        grid = grid_of(source.size, source.size)
        play_generated_games(source.size, blue_kind, red_kind, entropy, n_words, start, scores, decisions,
                             grid.neighbours, grid.action_hexes, grid.distance)
    else:
        game = source.game_for(None)
        play_fixed_games(game.static, game.new_initial_state().dynamic, blue_kind, red_kind, entropy, n_words,
                         start, scores, decisions)
    return scores, decisions
