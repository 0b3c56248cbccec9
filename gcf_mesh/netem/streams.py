"""Many links' whole runs of decisions at once, compiled with numba: what
:func:`~gcf_mesh.netem.schedule.link_decisions` decides for one link, for a batch of links
in one call.

A link's decisions are drawn from numpy's ``Generator(PCG64(link_seed))``
(:class:`~gcf_mesh.netem.link.LinkModel`). Made and drawn from in Python, that costs about
25 us a link (seeding the generator through its ``SeedSequence``, six calls of block draws),
which for the 957 links of 100 robots in groups of 5 is more than the whole run on the
compiled kernel. Here the same stream is computed in machine integers: the seed sequence's
hash (O'Neill's ``seed_seq`` as numpy implements it, pool of four 32-bit words), PCG64's
seeding and its 128-bit LCG with the XSL-RR output, doubles as ``(x >> 11) * 2**-53``,
normal draws by numpy's ziggurat (its tables as numba ships them for its own ``Generator``),
uniform jitter as ``-1 + 2 u``. Tests hold every state, draw and decision equal to numpy's
bit for bit, for many seeds, every kind of link and across blocks.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic
from numba.np.random import _constants as _zig  # numpy's ziggurat tables, as numba ports them
from numpy.typing import NDArray

from gcf_mesh.compiled import njit
from gcf_mesh.netem.link import _BLOCK, TICK_EPSILON, LinkConfig

__all__ = ["link_draws", "link_newest", "pcg64_state", "standard_normals"]

_M32 = np.uint64(0xFFFFFFFF)
_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
_MUL_HI = np.uint64(0x2360ED051FC65DA4)  # PCG's default 128-bit multiplier
_MUL_LO = np.uint64(0x4385DF649FCCF645)
_S16, _S32, _S58 = np.uint64(16), np.uint64(32), np.uint64(58)
_S63, _S11, _S8, _S1 = np.uint64(63), np.uint64(11), np.uint64(8), np.uint64(1)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_LOW8 = np.uint64(0xFF)
_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)
_TO_DOUBLE = 1.0 / 9007199254740992.0
_KI = np.asarray(_zig.ki_double, dtype=np.uint64)
_WI = np.asarray(_zig.wi_double, dtype=np.float64)
_FI = np.asarray(_zig.fi_double, dtype=np.float64)
_NOR_R = float(_zig.ziggurat_nor_r)
_NOR_INV_R = float(_zig.ziggurat_nor_inv_r)


@intrinsic
def _mulhi(typingctx: object, a: types.Type, b: types.Type) -> tuple[object, object]:
    """The high 64 bits of the 128-bit product ``a * b`` of two uint64: one machine
    multiply (LLVM's ``mul i128``), as PCG64's C code computes it."""
    sig = types.uint64(types.uint64, types.uint64)

    def codegen(
        context: object, builder: ir.IRBuilder, signature: object, args: list[ir.Value]
    ) -> object:
        wide = ir.IntType(128)
        product = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
        return builder.trunc(builder.lshr(product, ir.Constant(wide, 64)), ir.IntType(64))

    return sig, codegen


@njit
def _affine(
    hi: np.uint64,
    lo: np.uint64,
    a_hi: np.uint64,
    a_lo: np.uint64,
    c_hi: np.uint64,
    c_lo: np.uint64,
) -> tuple[np.uint64, np.uint64]:  # pragma: no cover - compiled
    """``a * x + c`` modulo 2**128 of ``x = (hi, lo)``: ``k`` LCG steps at once when
    ``(a, c)`` is :func:`_jump` ``k``."""
    new_hi = _mulhi(lo, a_lo) + lo * a_hi + hi * a_lo  # type: ignore[call-arg, arg-type]
    new_lo = lo * a_lo
    out_lo = new_lo + c_lo
    carry = _ONE if out_lo < new_lo else _ZERO
    return new_hi + c_hi + carry, out_lo


@njit
def _step(
    hi: np.uint64, lo: np.uint64, inc_hi: np.uint64, inc_lo: np.uint64
) -> tuple[np.uint64, np.uint64]:  # pragma: no cover - compiled
    """PCG64's LCG step: ``state * multiplier + inc`` modulo 2**128."""
    return _affine(hi, lo, _MUL_HI, _MUL_LO, inc_hi, inc_lo)


@njit
def _jump(
    k: int, inc_hi: np.uint64, inc_lo: np.uint64
) -> tuple[np.uint64, np.uint64, np.uint64, np.uint64]:  # pragma: no cover - compiled
    """The affine map ``(a, c)`` of ``k >= 0`` LCG steps of increment ``inc``, by squaring
    (the step ``x -> m x + inc`` composed with itself)."""
    a_hi, a_lo, c_hi, c_lo = _ZERO, _ONE, _ZERO, _ZERO  # the identity
    m_hi, m_lo, i_hi, i_lo = _MUL_HI, _MUL_LO, inc_hi, inc_lo  # 2**bit steps
    while k > 0:
        if k & 1:  # then 2**bit more steps: x -> m (a x + c) + i
            a_hi, a_lo = _affine(a_hi, a_lo, m_hi, m_lo, _ZERO, _ZERO)
            c_hi, c_lo = _affine(c_hi, c_lo, m_hi, m_lo, i_hi, i_lo)
        # Twice the steps: x -> m (m x + i) + i.
        i_hi, i_lo = _affine(i_hi, i_lo, m_hi, m_lo, i_hi, i_lo)
        m_hi, m_lo = _affine(m_hi, m_lo, m_hi, m_lo, _ZERO, _ZERO)
        k >>= 1
    return a_hi, a_lo, c_hi, c_lo


@njit
def _xsl_rr(hi: np.uint64, lo: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    """PCG64's XSL-RR output of the state ``(hi, lo)``: 64 bits."""
    value = hi ^ lo
    rot = hi >> _S58
    return (value >> rot) | (value << ((_ZERO - rot) & _S63))


@njit
def _to_double(bits: np.uint64) -> float:  # pragma: no cover - compiled
    """64 random bits as numpy's double in [0, 1): their top 53 bits times 2**-53."""
    return float(bits >> _S11) * _TO_DOUBLE


@njit
def _output(hi: np.uint64, lo: np.uint64) -> float:  # pragma: no cover - compiled
    """PCG64's XSL-RR output of the state ``(hi, lo)``, as a double in [0, 1)."""
    return _to_double(_xsl_rr(hi, lo))


@njit
def _hashmix(value: np.uint64, const: np.uint64) -> tuple[np.uint64, np.uint64]:
    # pragma: no cover - compiled
    """The seed sequence's hash of one word; returns it and the next hash constant."""
    value = (value ^ const) & _M32
    const = (const * _MULT_A) & _M32
    value = (value * const) & _M32
    return value ^ (value >> _S16), const


@njit
def _mix(x: np.uint64, y: np.uint64) -> np.uint64:  # pragma: no cover - compiled
    result = ((_MIX_L * x) - (_MIX_R * y)) & _M32
    return result ^ (result >> _S16)


@njit
def _seed(key: np.uint64) -> tuple[np.uint64, np.uint64, np.uint64, np.uint64]:
    # pragma: no cover - compiled
    """``PCG64(key)``'s state: ``(state_hi, state_lo, inc_hi, inc_lo)``."""
    # The key's 32-bit words, lowest first (one word for a key below 2**32, 0 included).
    words = np.zeros(2, dtype=np.uint64)
    words[0] = key & _M32
    words[1] = key >> _S32
    count = 2 if words[1] != _ZERO else 1
    pool = np.zeros(4, dtype=np.uint64)
    const = _INIT_A
    for i in range(4):
        pool[i], const = _hashmix(words[i] if i < count else _ZERO, const)
    for src in range(4):
        for dst in range(4):
            if src != dst:
                mixed, const = _hashmix(pool[src], const)
                pool[dst] = _mix(pool[dst], mixed)
    # generate_state(4, uint64): eight 32-bit words, paired low word first.
    state = np.zeros(8, dtype=np.uint64)
    const = _INIT_B
    for i in range(8):
        value = pool[i % 4] ^ const
        const = (const * _MULT_B) & _M32
        value = (value * const) & _M32
        state[i] = value ^ (value >> _S16)
    seed_hi, seed_lo = state[0] | (state[1] << _S32), state[2] | (state[3] << _S32)
    seq_hi, seq_lo = state[4] | (state[5] << _S32), state[6] | (state[7] << _S32)
    # pcg64_srandom_r: inc = (initseq << 1) | 1; step; state += initstate; step.
    inc_hi = (seq_hi << _S1) | (seq_lo >> _S63)
    inc_lo = (seq_lo << _S1) | _ONE
    hi, lo = _step(_ZERO, _ZERO, inc_hi, inc_lo)
    new_lo = lo + seed_lo
    carry = _ONE if new_lo < lo else _ZERO
    hi, lo = _step(hi + seed_hi + carry, new_lo, inc_hi, inc_lo)
    return hi, lo, inc_hi, inc_lo


@njit
def _next64(gen: NDArray[np.uint64]) -> np.uint64:  # pragma: no cover - compiled
    """The next 64 bits of the generator ``gen`` ``(state_hi, state_lo, inc_hi, inc_lo)``:
    step, then XSL-RR of the new state."""
    hi, lo = _step(gen[0], gen[1], gen[2], gen[3])
    gen[0], gen[1] = hi, lo
    return _xsl_rr(hi, lo)


@njit
def _next_double(gen: NDArray[np.uint64]) -> float:  # pragma: no cover - compiled
    return _to_double(_next64(gen))


@njit
def _normal(gen: NDArray[np.uint64]) -> float:  # pragma: no cover - compiled
    """numpy's ``random_standard_normal``: the ziggurat, its tail and its wedges."""
    while True:
        r = _next64(gen)
        idx = np.intp(r & _LOW8)
        r = r >> _S8
        rabs = (r >> _S1) & _MANTISSA
        x = float(rabs) * _WI[idx]
        if r & _ONE:
            x = -x
        if rabs < _KI[idx]:
            return x
        if idx == 0:
            while True:
                xx = -_NOR_INV_R * math.log1p(-_next_double(gen))
                yy = -math.log1p(-_next_double(gen))
                if yy + yy > xx * xx:
                    if (rabs >> _S8) & _ONE:
                        return -(_NOR_R + xx)
                    return _NOR_R + xx
        elif (_FI[idx - 1] - _FI[idx]) * _next_double(gen) + _FI[idx] < math.exp(-0.5 * x * x):
            return x


@njit
def _jitter(
    gen: NDArray[np.uint64], normal: bool, jitter: NDArray[np.float64], count: int
) -> None:  # pragma: no cover - compiled
    """``count`` jitter draws into ``jitter[:count]``: standard normal, or uniform on
    [-1, 1) as ``-1 + 2 u``."""
    for m in range(count):
        if normal:
            jitter[m] = _normal(gen)
        else:
            jitter[m] = -1.0 + 2.0 * _next_double(gen)


@njit
def _delay(latency: float, spread: float, jitter: float) -> float:  # pragma: no cover - compiled
    """A message's delay [s]: ``latency + spread * jitter``, at least 0."""
    late = latency + spread * jitter
    return late if late > 0.0 else 0.0


@njit
def _draw_link(
    key: np.uint64,
    params: NDArray[np.float64],
    count: int,
    gen: NDArray[np.uint64],
    uniforms: NDArray[np.float64],
    jitter: NDArray[np.float64],
    delivered: NDArray[np.bool_],
    delay: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """One link's ``count`` decisions into ``delivered``, ``delay`` ``(count,)``; ``params``
    as :func:`_params` lays them out, ``gen``, ``uniforms``, ``jitter`` scratch."""
    ideal, latency, spread, normal, loss = params[0], params[1], params[2], params[3], params[4]
    burst, p_gb, p_bg, loss_good, loss_bad = (
        params[5],
        params[6],
        params[7],
        params[8],
        params[9],
    )
    if ideal != 0.0:  # an ideal link draws nothing
        delivered[:count] = True
        delay[:count] = 0.0
        return
    gen[0], gen[1], gen[2], gen[3] = _seed(key)
    block = _BLOCK
    if burst == 0.0:  # only each message's loss draw is used: jump over the other two
        _draw_bernoulli(latency, spread, normal, loss, count, gen, jitter, delivered, delay)
        return
    bad = False
    for first in range(0, count, block):
        # Block by block in LinkModel._refill's order: 256 x 3 uniforms, then 256 jitter
        # draws (of the last block, those of its messages: nothing is drawn after them).
        for m in range(block):
            for c in range(3):
                uniforms[m, c] = _next_double(gen)
        last = min(block, count - first)
        _jitter(gen, normal != 0.0, jitter, last)
        for m in range(last):
            at = first + m
            delay[at] = _delay(latency, spread, jitter[m])
            lost = uniforms[m, 1] < loss
            if burst != 0.0:  # the Gilbert-Elliott chain steps before every message
                bad = (not (uniforms[m, 0] < p_bg)) if bad else uniforms[m, 0] < p_gb
                lost = lost or uniforms[m, 2] < (loss_bad if bad else loss_good)
            delivered[at] = not lost


@njit
def _draw_bernoulli(
    latency: float,
    spread: float,
    normal: float,
    loss: float,
    count: int,
    gen: NDArray[np.uint64],
    jitter: NDArray[np.float64],
    delivered: NDArray[np.bool_],
    delay: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """:func:`_draw_link` of a link without bursts: of each message's three uniforms only
    the second (the loss draw) is used, so the generator jumps the other two (one affine
    step of the LCG, :func:`_jump`, instead of three); the same stream, the same values."""
    block = _BLOCK
    inc_hi, inc_lo = gen[2], gen[3]
    a2_hi, a2_lo, c2_hi, c2_lo = _jump(2, inc_hi, inc_lo)  # to message 0's loss draw
    a3_hi, a3_lo, c3_hi, c3_lo = _jump(3, inc_hi, inc_lo)  # to the next message's
    for first in range(0, count, block):
        last = min(block, count - first)
        hi, lo = gen[0], gen[1]
        for m in range(last):
            if m == 0:
                hi, lo = _affine(hi, lo, a2_hi, a2_lo, c2_hi, c2_lo)
            else:
                hi, lo = _affine(hi, lo, a3_hi, a3_lo, c3_hi, c3_lo)
            delivered[first + m] = not (_output(hi, lo) < loss)
        # Past the block's last uniform: the last message's third, and those of the
        # messages after the run's end.
        a_hi, a_lo, c_hi, c_lo = _jump(1 + 3 * (block - last), inc_hi, inc_lo)
        gen[0], gen[1] = _affine(hi, lo, a_hi, a_lo, c_hi, c_lo)
        _jitter(gen, normal != 0.0, jitter, last)
        for m in range(last):
            delay[first + m] = _delay(latency, spread, jitter[m])


@njit
def _scratch() -> tuple[
    NDArray[np.uint64], NDArray[np.float64], NDArray[np.float64]
]:  # pragma: no cover - compiled
    """:func:`_draw_link`'s scratch, for a batch of links: ``gen``, ``uniforms``,
    ``jitter``."""
    return np.empty(4, dtype=np.uint64), np.empty((_BLOCK, 3)), np.empty(_BLOCK)


@njit
def _draw(
    keys: NDArray[np.uint64],
    params: NDArray[np.float64],
    count: int,
    delivered: NDArray[np.bool_],
    delay: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    gen, uniforms, jitter = _scratch()
    for n in range(keys.size):
        _draw_link(keys[n], params[n], count, gen, uniforms, jitter, delivered[n], delay[n])


@njit
def _newest(
    keys: NDArray[np.uint64],
    params: NDArray[np.float64],
    count: int,
    dt: float,
    min_ticks: NDArray[np.int64],
    newest: NDArray[np.int32],
) -> None:  # pragma: no cover - compiled
    gen, uniforms, jitter = _scratch()
    delivered = np.empty(count, dtype=np.bool_)
    delay = np.empty(count)
    best = np.empty(count, dtype=np.int64)
    for n in range(keys.size):
        _draw_link(keys[n], params[n], count, gen, uniforms, jitter, delivered, delay)
        # schedule.lockstep_arrivals: message m usable from m + max(min_ticks, ceil(D / dt
        # - eps)); schedule.newest_usable: the newest that is by each tick.
        best[:] = -1
        for m in range(count):
            if delivered[m]:
                lag = np.int64(math.ceil(delay[m] / dt - TICK_EPSILON))
                at = m + max(lag, min_ticks[n])
                if at < count and m > best[at]:
                    best[at] = m
        held = -1
        for k in range(count):
            held = max(held, best[k])
            newest[n, k] = held


def _params(configs: list[LinkConfig]) -> NDArray[np.float64]:
    """Each link's behaviour as one row of floats for the compiled draws."""
    params = np.zeros((len(configs), 10))
    for n, c in enumerate(configs):
        b = c.burst
        params[n] = (
            c.ideal,
            c.latency,
            c.jitter,
            c.jitter_dist == "normal",
            c.loss,
            b is not None,
            0.0 if b is None else b.p_good_to_bad,
            0.0 if b is None else b.p_bad_to_good,
            0.0 if b is None else b.loss_good,
            0.0 if b is None else b.loss_bad,
        )
    return params


def link_newest(
    configs: list[LinkConfig],
    keys: list[int],
    count: int,
    dt: float,
    min_ticks: NDArray[np.int64],
) -> NDArray[np.int32]:
    """``newest_usable(lockstep_arrivals(*link_draws(configs, keys, count), dt, min_ticks),
    count)`` (:mod:`gcf_mesh.netem.schedule`) in one pass a link, keeping nothing of a
    link but the result: the newest message each receiver holds at each tick (-1: none).

    ``min_ticks`` ``(L,)``: 1 for a robot's state, 0 for a pose or a command. Returns
    ``(L, count)`` int32."""
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    newest = np.empty((len(configs), count), dtype=np.int32)
    _newest(
        np.array(keys, dtype=np.uint64),
        _params(configs),
        count,
        float(dt),
        np.asarray(min_ticks, dtype=np.int64).reshape(len(configs)),
        newest,
    )
    return newest


@njit
def _normals(key: np.uint64, out: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    gen = np.empty(4, dtype=np.uint64)
    gen[0], gen[1], gen[2], gen[3] = _seed(key)
    for n in range(out.size):
        out[n] = _normal(gen)


def standard_normals(key: int, count: int) -> NDArray[np.float64]:
    """``Generator(PCG64(key)).standard_normal(count)`` as computed here (for tests)."""
    out = np.empty(count)
    _normals(np.uint64(key), out)
    return out


def pcg64_state(key: int) -> tuple[int, int]:
    """``PCG64(key).state``'s ``(state, inc)`` as computed here (for tests)."""
    hi, lo, inc_hi, inc_lo = _seed(np.uint64(key))
    return (int(hi) << 64) | int(lo), (int(inc_hi) << 64) | int(inc_lo)


def link_draws(
    configs: list[LinkConfig], keys: list[int], count: int
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """:func:`~gcf_mesh.netem.schedule.link_decisions` of every link of a batch: the link
    of ``configs[n]`` whose :func:`~gcf_mesh.netem.link_seed` is ``keys[n]``.

    Returns
    -------
    delivered : ndarray of bool, shape (L, count)
    delay : ndarray of float, shape (L, count)
        [s], as :func:`~gcf_mesh.netem.schedule.link_decisions` gives them, row by row.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    params = _params(configs)
    delivered = np.empty((len(configs), count), dtype=bool)
    delay = np.empty((len(configs), count))
    _draw(np.array(keys, dtype=np.uint64), params, count, delivered, delay)
    return delivered, delay
