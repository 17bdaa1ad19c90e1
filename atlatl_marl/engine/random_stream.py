"""A bit-exact copy of numpy's game generator that compiled kernels can seed and draw from.

Game i of a run seeded S draws from numpy's ``default_rng([S, i])``: a PCG64 bit generator
seeded through a SeedSequence, drawn by ``Generator.integers``. Creating that object costs
about 15 us and handing it to a compiled kernel another 11 us, a third of an L=5 game, so the
compiled loops re-implement the three published algorithms on a small uint64 array and seed
each game themselves. The draws are bit-identical to numpy's (tests compare them).

:func:`as_stream` views such a state array as an object with ``integers(low, high)``, so every
kernel that draws through ``rng.integers`` takes it exactly as it takes a numpy Generator;
:class:`GeneratorStream` lends a numpy generator's own state to such a kernel and takes it back.
"""

from __future__ import annotations

import numpy as np

from atlatl_marl.engine.compile import COMPILED, kernel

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



def entropy_words(seed: int) -> tuple[np.ndarray, int]:
    """A run seed as SeedSequence's 32-bit entropy words (least significant first), with room
    for a game index's words after them (see :func:`set_game_index`): ``(words, how many
    words the seed takes)``."""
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



_MASK64 = (1 << 64) - 1


class GeneratorStream:
    """A numpy generator's PCG64 state lent to a kernel as the game stream, whose draws cost a
    fraction of numba's ``Generator.integers`` and are the same numbers: ``take`` copies the
    generator's state into ``state``, the kernel draws, ``give_back`` sets the generator where
    the kernel left it, so the generator goes on exactly as if the kernel had drawn from it.
    Only for PCG64 generators (``usable``); kernels draw from the generator itself otherwise."""

    def __init__(self) -> None:
        self.state = np.zeros(STREAM_SIZE, np.uint64)

    @staticmethod
    def usable(rng: np.random.Generator) -> bool:
        return type(rng.bit_generator) is np.random.PCG64

    def take(self, rng: np.random.Generator) -> np.ndarray:
        d = rng.bit_generator.state
        state, inc = int(d["state"]["state"]), int(d["state"]["inc"])
        s = self.state
        s[STREAM_STATE_HIGH], s[STREAM_STATE_LOW] = state >> 64, state & _MASK64
        s[STREAM_INC_HIGH], s[STREAM_INC_LOW] = inc >> 64, inc & _MASK64
        s[STREAM_HAS_UINT32], s[STREAM_UINT32] = int(d["has_uint32"]), int(d["uinteger"])
        return s

    def give_back(self, rng: np.random.Generator) -> None:
        s = [int(x) for x in self.state]
        rng.bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": (s[STREAM_STATE_HIGH] << 64) | s[STREAM_STATE_LOW],
                      "inc": (s[STREAM_INC_HIGH] << 64) | s[STREAM_INC_LOW]},
            "has_uint32": s[STREAM_HAS_UINT32], "uinteger": s[STREAM_UINT32]}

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
    def as_stream(state):  # type: ignore[misc]  # the compiled path's intrinsic has no Python body
        raise RuntimeError("the game stream exists only where kernels are compiled")
