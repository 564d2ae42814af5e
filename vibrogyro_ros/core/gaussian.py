"""Normal draws for the noise sources, by the Box–Muller transform, one random word a pair.

numpy's ziggurat (``Generator.standard_normal``) costs 13–18 ns per draw on the machines this
project is benchmarked on. Its raw 64-bit words cost 2.2–2.6 ns each (a function-pointer call
per word, whatever the bit generator), while float32 ``log``, ``sqrt``, ``sin`` and ``cos``
are SIMD kernels of under 1 ns an element. So the words are the thing to save: each
Box–Muller pair takes **one** word ``w`` of ``rng``'s stream (``rng.bit_generator.random_raw``,
the words ``rng.random`` would turn into uniforms), split into

    k = w >> 20   (44 bits),   a = w & (2^20 − 1)   (20 bits),
    v = (k + ½) 2^-44 ∈ (0, 1),   θ = 2π a / 2^20,
    r = √(−2 ln v),   (z1, z2) = (r cos θ, r sin θ).

``v`` is uniform on a grid of 2^44 points and never 0, so ``r`` is finite (in float32 the
points within 2^-25 of 1 round to 1, ``r = 0``: 3e-8 of the pairs, where the normal law puts
3e-8 of its mass below r = 2.5e-4); the largest radius
is √(90 ln 2) ≈ 7.90, which cuts the normal law's tail beyond 7.9σ: 3e-15 of its probability
(once in 3e14 draws, or about once in 100 years of a 10 kHz run drawing eight a sample).
``θ`` takes 2^20 values; a statistic of one draw is then an average of a smooth periodic
function over 2^20 equispaced angles, which the trapezoid rule makes equal to the
continuous average to far below rounding, and the pairs' directions are 6e-6 rad apart.
Everything after the integer split runs in float32: ``k`` converts exactly below 2^24 (the
tail) and to 6e-8 relative above it, and the 6e-8 rounding of ``r`` and ``θ`` perturbs each
draw by that fraction of itself, far below any statistic a run can resolve. (The previous
version drew two uniforms a pair, 53 bits for the radius: its tail reached 8.6σ, at twice
the words.) The draws are a deterministic function of ``rng``'s stream.

A caller that scales the draws at once (the pick-off noise, its σ and the ADC's step) passes
per-pair factors, folded into the radius pass at no cost.

A consumer that asks for a few hundred draws at a time (sim_node's blocks) pays numpy's
per-call cost of every pass, about 20 µs a call on the benchmark machine against 5 µs for
the arithmetic of 1280 draws. :class:`NormalStream` draws a chunk at a time and hands the
draws out in order: the same sequence as one large :func:`standard_normal` call, however
the requests are sized.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from functools import lru_cache
from typing import ParamSpec, TypeVar

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.core.arrays import FloatArray

#: Draws a :class:`NormalStream` makes at a time (128 kB): about a dozen of sim_node's
#: 320-sample blocks of four channels share one call's fixed cost.
STREAM_CHUNK = 1 << 14

_ANGLE_BITS = 20
_RADIUS_BITS = 64 - _ANGLE_BITS
_ANGLE_MASK = np.uint64((1 << _ANGLE_BITS) - 1)
_SHIFT = np.uint64(_ANGLE_BITS)
_V_SCALE = np.float32(2.0**-_RADIUS_BITS)
_ANGLE_STEP = np.float32(2.0 * math.pi / 2**_ANGLE_BITS)
#: Pairs per Box–Muller pass: 256 kB of words, and the float32 temporaries, stay in L2.
_PIECE_PAIRS = 1 << 15
#: The largest |draw|: √(−2 ln v) at the smallest ``v = 2^-45``.
MAX_RADIUS = math.sqrt(2.0 * (_RADIUS_BITS + 1) * math.log(2.0))


def standard_normal(
    rng: np.random.Generator,
    shape: int | tuple[int, ...],
    *,
    out: FloatArray | None = None,
    pair_scale: Sequence[float] | None = None,
) -> FloatArray:
    """Independent N(0, 1) draws of the given shape (float64), one word of ``rng`` a pair.

    Draws ``2j`` and ``2j + 1`` of the flat output are the cosine and sine branches of the
    pair made from word ``j``, so a stream split into blocks of even size gives the same
    draws as one block (odd sizes use and drop one extra branch). ``out`` (C-contiguous
    float64 of that shape, even size) is filled instead of a new array. With
    ``pair_scale`` = ``(s_0, …, s_{p−1})`` (finite, ≥ 0), pair ``j`` is multiplied by
    ``s_{j mod p}``, i.e. N(0, s²) draws; ``p`` must be a power of two and the size a
    multiple of ``2p``.
    """
    dims = _request(shape, out, even=True)
    size = math.prod(dims)
    half = (size + 1) // 2
    r2 = _radius_factors(pair_scale, size)
    buf = np.empty(2 * half) if out is None else out.reshape(-1)
    # In pieces that stay in cache (a piece is a whole number of scale periods, and pairs
    # are adjacent, so the piece size changes nothing).
    step = 2 * _PIECE_PAIRS
    for lo in range(0, 2 * half, step):
        _box_muller(rng, buf[lo : lo + step], r2)
    return buf[:size].reshape(dims)


def _request(
    shape: int | tuple[int, ...], out: FloatArray | None, *, even: bool
) -> tuple[int, ...]:
    """The dimensions of a request, checked with its ``out`` (of an even size if ``even``)."""
    dims = (shape,) if isinstance(shape, int) else tuple(shape)
    if any(d < 0 for d in dims):
        raise ValueError(f"shape: dimensions must be >= 0, got {shape!r}")
    if out is not None and (
        out.dtype != np.float64
        or out.shape != dims
        or not out.flags.c_contiguous
        or (even and math.prod(dims) % 2)
    ):
        size = " (even)" if even else ""
        raise ValueError(f"out: must be C-contiguous float64 of the requested{size} size")
    return dims


def _radius_factors(pair_scale: Sequence[float] | None, size: int) -> NDArray[np.float32]:
    """``−2 s²`` per pair of a piece (the factor of ``ln v`` under the square root)."""
    if pair_scale is None:
        return _tiled_factors((-2.0,))
    s = tuple(float(f) for f in pair_scale)
    p = len(s)
    if not all(math.isfinite(f) and f >= 0.0 for f in s):
        raise ValueError(f"pair_scale: must be finite factors >= 0, got {pair_scale!r}")
    # A power of two up to a piece keeps every piece on a whole number of periods.
    if p == 0 or p & (p - 1) or p > _PIECE_PAIRS or size % (2 * p):
        raise ValueError(
            f"pair_scale: needs a power-of-two count of factors dividing the pairs"
            f" ({size // 2}), got {p}"
        )
    return _tiled_factors(tuple(-2.0 * f * f for f in s))


@lru_cache(maxsize=16)
def _tiled_factors(factors: tuple[float, ...]) -> NDArray[np.float32]:
    """The factors repeated over a piece's pairs (read-only, cached: a tile is 128 kB)."""
    if len(factors) == 1:
        out = np.full(1, factors[0], dtype=np.float32)
    else:
        out = np.tile(np.array(factors, dtype=np.float32), _PIECE_PAIRS // len(factors))
    out.setflags(write=False)
    return out


def _box_muller(rng: np.random.Generator, buf: FloatArray, r2: NDArray[np.float32]) -> None:
    """Fill ``buf`` (even length) with Box–Muller pairs, one word of ``rng`` each."""
    half = buf.shape[0] // 2
    words = np.asarray(rng.bit_generator.random_raw(half), dtype=np.uint64)
    # The radius from the top 44 bits: as int64 (non-negative) they convert to float32 in
    # one SIMD pass, which uint64 does not.
    v = np.right_shift(words, _SHIFT).view(np.int64).astype(np.float32)
    v += np.float32(0.5)
    v *= _V_SCALE
    np.log(v, out=v)
    v *= r2[:half] if r2.shape[0] > 1 else r2[0]
    np.sqrt(v, out=v)
    np.bitwise_and(words, _ANGLE_MASK, out=words)
    theta = words.view(np.int64).astype(np.float32)
    theta *= _ANGLE_STEP
    # The products in float32 in place, then one widening copy into each strided half:
    # ≈ 0.4 ns a pair cheaper than a float32 product written straight to float64 (the
    # same values: that product is float32 too, then cast).
    trig = np.sin(theta)
    trig *= v
    buf[1::2] = trig
    np.cos(theta, out=trig)
    trig *= v
    buf[0::2] = trig


_P = ParamSpec("_P")
_T = TypeVar("_T")


class NoiseWorker:
    """The one thread on which :class:`NormalStream` draws (and a record's noise tasks) run.

    One thread, so that its tasks run one at a time in the order submitted: what keeps a
    stream's chunks in its Generator's order. (A pool of several threads drew chunks of one
    Generator at once, out of order; a process pool pickled the Generator and drew the same
    chunk twice. Neither is accepted.) :func:`~vibrogyro_ros.core.noise.noise_worker` makes
    one and shuts it down.
    """

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vibrogyro-noise")

    def submit(self, fn: Callable[_P, _T], /, *args: _P.args, **kwargs: _P.kwargs) -> Future[_T]:
        """Run ``fn(*args, **kwargs)`` after the tasks submitted before it."""
        return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self) -> None:
        """Cancel the tasks not started, wait for the one running, end the thread."""
        self._pool.shutdown(wait=True, cancel_futures=True)


def check_worker(worker: object) -> NoiseWorker | None:
    """``worker`` as a :class:`NoiseWorker` or ``None``; ``ValueError`` naming it otherwise."""
    if worker is not None and not isinstance(worker, NoiseWorker):
        raise ValueError(
            f"worker: must be a NoiseWorker (one thread, tasks in order) or None, got "
            f"{type(worker).__name__}"
        )
    return worker


class NormalStream:
    """N(0, 1) draws of one Generator, made :data:`STREAM_CHUNK` at a time, handed out in order.

    The draws handed out, concatenated, are ``standard_normal(rng, total)`` (the same
    values, the same words of ``rng``) whatever the sizes of the requests, odd ones included:
    a consumer's results do not depend on how it splits its work. The Generator is the
    stream's own: drawing from it elsewhere would take words the buffer has not handed out.

    With a ``worker`` (a :class:`NoiseWorker`, which may serve several streams), the next
    ``ahead`` chunks are drawn there while the consumer uses the current one. The
    draws are the same values: each chunk is the Generator's next, in the order of
    submission, so only *where* they are computed changes, never what they are. numpy
    releases the GIL in its random and element-wise kernels, so on a second core the
    draws, most of the noise's cost, overlap the integration (docs/noise.md).

    A request that fits in the current chunk is handed out as a view of it (never handed
    out twice, so the consumer may work on it in place); others are copied.

    With ``pair_scale`` (as in :func:`standard_normal`) the draws are N(0, s²), folded into
    the Box–Muller radius at no cost: draw ``i`` of the stream (counted from its start)
    has ``s`` = ``pair_scale[(i // 2) mod p]``, so a consumer that asks in rows of ``2p``
    gets the same scales in the same columns; chunk sizes are then multiples of ``2p``.

    ``total``, when the consumer knows how many draws it will ask for in all: the worker
    draws no further ahead than that, and the last chunk is cut to it (even-sized), so
    nothing is drawn in vain (draws beyond it are still served, made on demand).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        chunk: int = STREAM_CHUNK,
        worker: NoiseWorker | None = None,
        ahead: int = 1,
        total: int | None = None,
        pair_scale: Sequence[float] | None = None,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: must be a numpy.random.Generator, got {type(rng).__name__}")
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 2 or chunk % 2:
            raise ValueError(f"chunk: must be an even int >= 2, got {chunk!r}")
        if isinstance(ahead, bool) or not isinstance(ahead, int) or ahead < 1:
            raise ValueError(f"ahead: must be an int >= 1, got {ahead!r}")
        if total is not None and (
            isinstance(total, bool) or not isinstance(total, int) or total < 0
        ):
            raise ValueError(f"total: must be an int >= 0 or None, got {total!r}")
        self._scale = None if pair_scale is None else tuple(float(f) for f in pair_scale)
        self._quantum = 2 if self._scale is None else 2 * len(self._scale)
        if self._scale is not None:
            _radius_factors(self._scale, self._quantum)  # checks the factors by name
        if chunk % self._quantum:
            raise ValueError(f"chunk: must be a multiple of 2 x len(pair_scale), got {chunk!r}")
        self.rng = rng
        self._chunk = chunk
        self._worker = check_worker(worker)
        self._closed = False
        self._ahead = ahead
        self._total = total
        self._drawn = 0  # draws made or handed to the worker so far
        self._pending: deque[Future[FloatArray]] = deque()
        self._buf = np.empty(0)
        self._pos = 0

    def normal(self, shape: int | tuple[int, ...], *, out: FloatArray | None = None) -> FloatArray:
        """The stream's next draws, as an array of ``shape`` (or in ``out``), float64."""
        if self._closed:
            raise ValueError("stream: closed (its Generator's next words are spent)")
        dims = _request(shape, out, even=False)
        need = math.prod(dims)
        if need and self._pos == self._buf.shape[0]:
            self._refill()
        if out is None and need <= self._buf.shape[0] - self._pos:
            view = self._buf[self._pos : self._pos + need]
            self._pos += need
            return view.reshape(dims)
        res = np.empty(dims) if out is None else out
        flat = res.reshape(-1)
        done = 0
        while done < need:
            if self._pos == self._buf.shape[0]:
                # The buffer is spent (it ends on a pair): without a worker, a long
                # request's even part comes straight from the Generator, which continues
                # the same sequence (with one, the next draws are already in its chunks).
                direct = (need - done) // self._quantum * self._quantum
                if self._worker is None and direct >= self._chunk:
                    self._draw(direct, out=flat[done : done + direct])
                    self._drawn += direct
                    done += direct
                    continue
                self._refill()
            take = min(need - done, self._buf.shape[0] - self._pos)
            flat[done : done + take] = self._buf[self._pos : self._pos + take]
            self._pos += take
            done += take
        return res

    def put_back(self, draws: FloatArray) -> None:
        """Return the last ``draws.size`` draws handed out, to be handed out again next.

        ``draws`` must be those draws, unchanged and in order (the tail of the last
        requests): for a consumer that drew a block ahead and used only its head (the
        closed loop's batch that stops early). The stream then continues as if only the
        head had been asked for: the same values, at the same positions (and scales).
        """
        if self._closed:
            raise ValueError("stream: closed (its Generator's next words are spent)")
        flat = np.ascontiguousarray(draws, dtype=np.float64).reshape(-1)
        m = flat.shape[0]
        if not m:
            return
        pos = self._pos
        # still in the buffer, just before the position (the usual case): step back
        if m <= pos and self._buf[pos - m : pos].ctypes.data == flat.ctypes.data:
            self._pos = pos - m
            return
        # else ahead of what is left; the buffer still ends where the Generator stands
        self._buf = np.concatenate((flat, self._buf[pos:]))
        self._pos = 0

    @property
    def pair_scale(self) -> tuple[float, ...] | None:
        """The factors folded into the draws (``None``: N(0, 1) draws)."""
        return self._scale

    def start(self, *, first: int | None = None) -> None:
        """Have the worker begin on the first chunk now, before the first request.

        For a consumer that knows it will draw: its first request then waits less (without
        a worker, or once drawing, nothing happens). ``first`` (even, >= 2) makes the first
        chunk that size instead of a whole one, for a first request known to be smaller
        (the wait for it shorter still). The values are the same.
        """
        if first is not None and (
            isinstance(first, bool)
            or not isinstance(first, int)
            or first < 2
            or first % self._quantum
        ):
            raise ValueError(
                f"first: must be a positive multiple of {self._quantum} (even), got {first!r}"
            )
        if self._worker is not None and not self._pending and self._drawn == 0 and self._total != 0:
            size = self._take(first)
            self._pending.append(self._worker.submit(self._draw, size))

    def close(self) -> None:
        """End the stream: cancel the draws queued on the worker, wait for one running.

        Nothing of it is left on the worker afterwards (for a consumer that stops early, on
        an error say). Drawing from it afterwards is refused: a chunk drawn and dropped
        would leave a gap in the sequence.
        """
        self._closed = True
        for fut in self._pending:
            fut.cancel()
        for fut in self._pending:
            if not fut.cancelled():
                fut.exception()  # waits; its error, if any, no longer concerns anyone
        self._pending.clear()

    def _refill(self) -> None:
        """The next chunk as the buffer (drawn here, or the worker's oldest pending one)."""
        if self._worker is None or not (self._pending or self._within_total()):
            self._buf = self._draw(self._take())
        else:
            while len(self._pending) <= self._ahead and self._within_total():
                self._pending.append(self._worker.submit(self._draw, self._take()))
            self._buf = self._pending.popleft().result()
        self._pos = 0

    def _draw(self, size: int, *, out: FloatArray | None = None) -> FloatArray:
        """The Generator's next ``size`` draws (a multiple of the quantum), scaled."""
        return standard_normal(self.rng, size, out=out, pair_scale=self._scale)

    def _within_total(self) -> bool:
        return self._total is None or self._drawn < self._total

    def _take(self, size: int | None = None) -> int:
        """The size of the next chunk (counted as drawn): a whole one, or what ``total`` leaves."""
        size = self._chunk if size is None else size
        if self._total is not None and self._drawn < self._total:
            left = self._total - self._drawn
            size = min(size, -(-left // self._quantum) * self._quantum)
        self._drawn += size
        return size


#: Where noise sources take their normals: a Generator (drawn per request) or a stream.
NormalSource = np.random.Generator | NormalStream


def check_source(rng: object) -> NormalSource:
    """``rng`` as a :data:`NormalSource`; ``ValueError`` naming ``rng`` otherwise."""
    if not isinstance(rng, np.random.Generator | NormalStream):
        raise ValueError(
            f"rng: must be a numpy.random.Generator or a NormalStream, got {type(rng).__name__}"
        )
    return rng


def draw_normal(
    source: NormalSource, shape: int | tuple[int, ...], *, out: FloatArray | None = None
) -> FloatArray:
    """N(0, 1) draws from ``source``: :func:`standard_normal` or :meth:`NormalStream.normal`."""
    if isinstance(source, NormalStream):
        return source.normal(shape, out=out)
    return standard_normal(source, shape, out=out)
