"""Numba kernels: ERA*, relaxed A* (RA*), exact A* and weighted A* on a padded 3-D grid. Not user API.

Arrays in, status codes and arrays out; this module imports only numpy and numba.
`era_route.search` owns the arrays, validates arguments and turns codes into errors.

Grid. The caller pads every layer of the (layers, rows, cols) grid with a ring of blocked
cells, so a node is a flat index into (layers, rows + 2, cols + 2) and a planar neighbour is
node + delta with no bounds check. Moves 0..7 are planar (numbering of `era_route.grid`),
8 is up a layer and 9 down (checked against the layer count). `blocked` is bool (True = blocked);
`forbidden` is uint16 with bit k forbidding the move k out of a node (a length-1 array when
there is none).

Costs, held exactly. A cost is p + q*sqrt(2) + v*via_cost for int32 counters p, q, v
(orthogonal units, diagonal units, vias). The float key that orders the queue is computed
afresh from the counters each time, never accumulated, so there is no drift: for
|p|, |q| < 2**22, distinct p + q*sqrt(2) differ by at least 1/(|p| + sqrt(2)|q|) ~ 9.9e-8
(as |p^2 - 2q^2| >= 1) while the float error stays below about 2e-9, a 50x margin, so
comparing keys is comparing exact values (exactly so for integer via costs).

Node state. `mark[n] = gen << MARK_SHIFT | closed << 4 | (pred + 1)` (int32) holds the
query stamp (n belongs to the current query only if `mark >> MARK_SHIFT == gen`, so nothing
proportional to the grid is cleared between queries), A*'s closed flag and the move that
reached n (pred = -1 at a start). It is the only per-node array read for every neighbour,
so it is kept compact; ERA* and RA* test the stamps of all 8 planar neighbours without a
branch (a bit mask of the undiscovered ones, ANDed with the free moves) and then walk only
the remaining moves, in increasing order, by their lowest set bit (`_tz`, one instruction).
A* keeps the rest in a record of four int32 `rec[n] = (next, p, q, v)`: `next` links n into
its queue bucket, p, q, v are its g. ERA* and RA* never touch rec: a node is queued once and
never updated, so its counters (ERA*'s D, RA*'s g) travel in its queue entry (below).

Queue. Keys never decrease while a query runs and a push exceeds the last pop by at most
`window` (2*sqrt(2) for ERA*/RA*, 4*sqrt(2) for A*, or the via cost), so the open list is a
circular array of buckets of width 1/BUCKET_SCALE, each a singly linked list of nodes kept
in key order with ties in insertion order (FIFO). `tkey[b]` is the key of bucket b's tail,
so a push appends in O(1) unless keys in one bucket differ (rare, only for keys that agree
to within a bucket width), then it walks the bucket from its head, recomputing the keys
from the counters. With BUCKET_SCALE = 512 two different p + q*sqrt(2) share a bucket
only if their q differ by >= 408 (the convergents of sqrt(2)), so on grids of up to a few
hundred cells per side the walk never happens. Buckets come in groups of 64 with a uint64
occupancy bitmap each (`gmask`: bit b of gmask[g] is set if bucket 64*g + b is non-empty;
a pop that empties a bucket clears it, A*'s unlink leaves it for the scan to clear, which
measured faster). The scan for the next non-empty bucket skips empty groups whole and finds
the next bucket inside a group by its lowest set bit (`_ctz`, LOW_BIT on 10-bit chunks); a
query empties only the groups the previous one left non-empty (it stopped at the goal), not
every bucket: with a large via cost there are many. (For non-integer via costs different
keys can share a bucket more often; the walk keeps them in order.)
A* also keeps `prv` (a doubly linked list) to unlink a node whose g
improves. Pops take the head of the lowest non-empty bucket: O(1) amortised.

ERA*/RA* queue entries. For ERA* and RA* a bucket is not a list linked through the node
records but a FIFO of entries in chunks of CHUNK entries from a pool (`prv` is the pool for
them, grown by `Searcher.find` up to `pool_size`, which never runs out; a chunk's last entry links to the
next chunk, emptied chunks go on a free list, and chunk 0 holds the free list's head and the
next fresh chunk, reset per query). An entry is 8 int32: the node, its counters p, q, v, its
layer, row and column and (ERA*) the feature code of its goal offset, all written by the
push. `head[b]`/`tail[b]` are the first and the next free entry of bucket b. So a pop reads
one entry from a line that the pops before it brought in, not the record of a node pushed
long ago (a cache miss on large maps), the next node is known without waiting for that
record, and the work on the popped node's cell (its coordinates and feature code) was done
at its push, off the path from one pop to the next. Measured on the MovingAI queries: about
10 % less time in sum (large queries 11 % less, queries under 10000 expansions up to 5 %
more). The kernel
drops repeated starts (the first occurrence stays), orders them by key h(start) (stable)
and feeds them in lazily, so their keys may spread over any range; a start is fed as soon
as the queue minimum reaches its FEED_SCALE bucket, which makes the order (and so the
returned path) independent of BUCKET_SCALE.

Integer buckets (ERA*, RA*). The bucket of a key P + q*sqrt(2) (P = p + v*via_cost, for an
integer via cost) is computed from the integers, `_ibucket`: BUCKET_SCALE*P +
floor(q * QMUL / 2**32) with QMUL = round(BUCKET_SCALE*sqrt(2) * 2**32), not as
floor(key * BUCKET_SCALE) from the float key. The value is the same up to 2**-33 per unit of
q (QMUL's rounding), so it is non-decreasing in the exact key while P, q < IKEY_LIMIT = 2**19:
two distinct keys there differ by at least 1/(2**19 * (1 + sqrt(2))) = 2**-20.3, i.e. 2**-11.3
buckets, while the two approximations err by at most 2 * 2**19 * 2**-33 = 2**-13 buckets
together; equal keys have equal (P, q).
So the queue holds the same order (key, then FIFO) as with float buckets, and the result is
identical. What it saves: the store and load addresses of a push (tail, tkey, head, the
tail's link) no longer wait for the float chain (int to float, multiply, add, floor, float
to int), and the loads of the next expansion, which the processor orders after those stores,
wait less (measured: one store to tkey at the float bucket costs 7 ns a node, at the integer
one 3). A push whose key reaches IKEY_LIMIT returns RANGE and `era_route.search` reruns the
query with float buckets (`SEARCH_FLOAT`), which is also the kernel for a non-integer via
cost on several layers. A* keeps float buckets (its `_unlink` recomputes them from keys).

Path. `path_cells` walks the predecessors from the goal once to count the nodes and the
orthogonal, diagonal and via moves, then fills the (n, 2) or (n, 3) unpadded cells.
`flat_cells` validates a start array and turns it into flat indices.

Coordinates. Row, column and layer come from the flat index by multiplying with a
precomputed reciprocal, not by integer division: for t = r*C + c with 0 <= c < C,
(t + 0.5) * (1/C) lies strictly inside (r, r + 1) with a margin of 0.5/C, far above the
rounding error while t*C < 2**50.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.core.extending import overload
from numba.cpython.unsafe.numbers import trailing_zeros

from .tables import CASE_OF_CODE, INC_P, INC_Q

NUMBA_OPTS = dict(cache=True, nogil=True)  # no fastmath: path choice needs exact comparisons
INLINE = dict(NUMBA_OPTS, inline="always")  # scalar helpers only: array arguments of an
# inlined or called function cost atomic reference counting in the hot loop

FOUND = 0
NOT_FOUND = 1
LIMIT = 2  # max_expansions reached

ALG_ERA = 0
ALG_RA = 1
ALG_ASTAR = 2

SQRT2 = np.sqrt(2.0)
BUCKET_SHIFT = 9
BUCKET_SCALE = float(1 << BUCKET_SHIFT)  # K: buckets per unit of cost (any value gives the same results)
QMUL = round(BUCKET_SCALE * 2**0.5 * 2**32)  # BUCKET_SCALE * sqrt(2) in 32.32 fixed point
IKEY_LIMIT = 2**19  # integer buckets: P and q of every key below this (see the module docstring)
RANGE = 6  # a key reached IKEY_LIMIT: the caller reruns the query with float buckets
GROUP_SHIFT = 6  # buckets come in groups of 64 with an occupancy bitmap each (uint64)
GROUP_MASK = (1 << GROUP_SHIFT) - 1
U1 = np.uint64(1)  # bitmap constants, unsigned so that no operation overflows (also under
U10 = np.uint64(10)  # NUMBA_DISABLE_JIT, where they are numpy scalars)
U1023 = np.uint64(1023)
CHUNK_SHIFT = 4  # ERA*/RA* buckets: chunks of 2**CHUNK_SHIFT entries (the last links on)
CHUNK = 1 << CHUNK_SHIFT
CHUNK_LAST = CHUNK - 1
ENTRY = 8  # an entry (int32): node, p, q, v, then layer, row, column and ERA*'s feature code
QUEUE_FULL = 7  # the chunk pool ran out (never with `pool_size`'s bound)
FEED_SCALE = 64.0  # granularity at which the starts join the queue (fixes the tie order)

# node record fields, and the layout of mark = gen << MARK_SHIFT | closed << 4 | (pred + 1)
F_NEXT = 0
F_P = 1
F_Q = 2
F_V = 3
REC_FIELDS = 4
MARK_SHIFT = 5
CLOSED_BIT = 16
GEN_LIMIT = 2**26 - 1  # gen must stay below this (mark is int32)

# planar moves (dr, dc) in era_route.grid's numbering
DR = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
DC = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)

# ERA* increments by feature code and move: INC_PQ[code, k] = (p, q), the 28 matrices of
# `era_route.tables` indexed directly by the feature code (one table look-up, not two)
INC_P_CODE = np.ascontiguousarray(INC_P[CASE_OF_CODE]).astype(np.int32)
INC_Q_CODE = np.ascontiguousarray(INC_Q[CASE_OF_CODE]).astype(np.int32)


# LOW_BIT[m]: the lowest set bit of a 10-bit move set m (m > 0), to walk the moves in order
LOW_BIT = np.array([0] + [(m & -m).bit_length() - 1 for m in range(1, 1 << 10)], dtype=np.uint8)


def n_buckets(window: float) -> int:
    """Bucket count (a power of two) that holds every key within `window` of the minimum."""
    need = int(window * BUCKET_SCALE) + 4
    nb = 64
    while nb < need:
        nb *= 2
    return nb


def pool_size(n: int, nb: int) -> int:
    """Length of an ERA*/RA* chunk pool that can never run out on a grid of n nodes with nb
    buckets: the queue holds each node at most once, and each bucket wastes at most two
    chunks in part (its first, consumed from the front, and its last), plus chunk 0."""
    return (n // (CHUNK - 1) + 2 * nb + 2) * CHUNK * ENTRY


def new_node_state(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(mark, rec) for a grid of n nodes; the marks hold generation 0, never a query's."""
    return np.full(n, 0, dtype=np.int32), np.full((n, REC_FIELDS), 0, dtype=np.int32)


# --- small helpers ------------------------------------------------------------------------

@njit(**INLINE)
def _key(p, q, v, via_cost):
    return (p + v * via_cost) + q * SQRT2


@njit(**INLINE)
def _ix(i):
    """An index known to be >= 0, as unsigned: numba then skips the wraparound of negative
    indices (a sign test, a load of the length and an add on every access: measured 20-30 %
    of ERA*'s time)."""
    return np.uint64(i)


@njit(**INLINE)
def _bucket(key, scale):
    return np.int64(np.floor(key * scale))


@njit(**INLINE)
def _ibucket(P, q):
    """The bucket of the key P + q*sqrt(2) (integers 0 <= P, q < IKEY_LIMIT), by integer
    arithmetic: BUCKET_SCALE * P + floor(q * QMUL / 2**32). See "Integer buckets" in the
    module docstring."""
    return (np.int64(P) << BUCKET_SHIFT) + ((np.int64(q) * QMUL) >> 32)


@njit(**INLINE)
def _div(t, inv):
    """t // d for 0 <= t, given inv = 1 / d (see Coordinates in the module docstring)."""
    return np.int64((t + 0.5) * inv)


@njit(**INLINE)
def _cell(node, has_v, SL, SR, inv_sl, inv_sr):
    """(layer, row, col) of the padded flat index `node` (SL nodes a layer, SR a row; inv_sl,
    inv_sr their reciprocals); without has_v (one layer) the layer is 0 and not divided out."""
    layer = 0
    t = node
    if has_v:
        layer = _div(node, inv_sl)
        t = node - layer * SL
    r = _div(t, inv_sr)
    return layer, r, t - r * SR


@njit(**INLINE)
def _step(layer, r, c, k):
    """(layer, row, col) after move k from (layer, r, c): planar moves 0..7 by DR, DC, 8 up a
    layer, 9 down. (Written with one return: so the kernels compile to the instructions of
    these lines written out; with two, ERA*'s differed and RA* with a separate layer test ran
    4 % slower.)"""
    ly = layer
    if k < 8:
        rr = r + DR[_ix(k)]
        cc = c + DC[_ix(k)]
    else:
        rr = r
        cc = c
        ly = layer + 1 if k == 8 else layer - 1
    return ly, rr, cc


@njit(**INLINE)
def _offsets(SR, SL):
    """The flat index offsets of moves 0..9 (8 planar by DR, DC; up, down a layer) on a grid
    of SR nodes a row and SL a layer."""
    delta = np.empty(10, dtype=np.int64)
    for k in range(8):
        delta[k] = DR[k] * SR + DC[k]
    delta[8] = SL
    delta[9] = -SL
    return delta


@njit(**INLINE)
def _octile_key(node, p, q, v, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
    """g + h(node) for g = (p, q, v): the RA*/A* key."""
    _layer, r, c = _cell(node, True, SL, SR, inv_sl, inv_sr)
    a = abs(gc - c)
    b = abs(gr - r)
    lo = min(a, b)
    return _key(p + (max(a, b) - lo), q + lo, v, via_cost)


@njit(**INLINE)
def _no_corner_cutting(free):
    """Clear the diagonal bits of `free` (bit k: planar move k is free) whose two
    orthogonal neighbours are not both free."""
    o = free & 0x55
    return free & (0x55 | (((o << 1) & ((o >> 1) | (o << 7))) & 0xAA))


@njit(**INLINE)
def _era_code(dx, dy):
    """Feature code (0..215) of the goal offset: selects ERA*'s increment matrix."""
    a = abs(dx)
    b = abs(dy)
    sx = np.int64(dx > 0) - np.int64(dx < 0)
    sy = np.int64(dy > 0) - np.int64(dy < 0)
    sab = np.int64(a > b) - np.int64(a < b)
    code = ((sx + 1) * 3 + (sy + 1)) * 3 + (sab + 1)
    return ((code * 2 + np.int64(a == 1)) * 2 + np.int64(b == 1)) * 2 + np.int64(abs(a - b) == 1)


def _tz(m):
    """Index of the lowest set bit of an integer m > 0: one instruction (tzcnt) when compiled,
    this plain Python under NUMBA_DISABLE_JIT."""
    m = int(m)
    return (m & -m).bit_length() - 1


@overload(_tz, jit_options=dict(cache=True))
def _tz_jit(m):
    def impl(m):
        return np.int64(trailing_zeros(m))
    return impl


@njit(**INLINE)
def _ctz(m, low_bit):
    """Index of the lowest set bit of a non-zero uint64 m (low_bit: LOW_BIT, 10-bit chunks)."""
    c = 0
    while (m & U1023) == 0:
        m = m >> U10
        c += 10
    return c + np.int64(low_bit[m & U1023])


# --- the bucket queue (the hot paths, pop and append, are written out in `search`: a call,
# inlined or not, would pass every array and pay for reference counting) ------------------

@njit(**NUMBA_OPTS)
def _key_of(node, era, rec, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
    """The queue key of an open node, recomputed from its counters."""
    p = rec[node, F_P]
    q = rec[node, F_Q]
    v = rec[node, F_V]
    if era:
        return _key(p, q, v, via_cost)
    return _octile_key(node, p, q, v, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)


@njit(**NUMBA_OPTS)
def _push(node, key, s, rec, head, tail, tkey, gmask, prv, dbl,
          era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
    """Insert node with `key` into bucket s (its bucket & mask) after every queued node
    whose key is <= key (dbl: keep prv)."""
    t = tail[s]
    if t == -1 or tkey[s] <= key:  # append
        if t == -1:
            head[s] = node
            gmask[s >> GROUP_SHIFT] |= U1 << np.uint64(s & GROUP_MASK)
        else:
            rec[t, F_NEXT] = node
        rec[node, F_NEXT] = -1
        if dbl:
            prv[node] = t
        tail[s] = node
        tkey[s] = key
        return
    # keys in this bucket differ: find the last node with key <= ours (the tail's is larger)
    m = head[s]
    if _key_of(m, era, rec, via_cost, gr, gc, SL, SR, inv_sl, inv_sr) > key:
        rec[node, F_NEXT] = m
        head[s] = node
        if dbl:
            prv[node] = -1
            prv[m] = node
        return
    while True:
        nx = rec[m, F_NEXT]
        if _key_of(nx, era, rec, via_cost, gr, gc, SL, SR, inv_sl, inv_sr) > key:
            break
        m = nx
    rec[m, F_NEXT] = node
    rec[node, F_NEXT] = nx
    if dbl:
        prv[node] = m
        prv[nx] = node


@njit(**NUMBA_OPTS)
def _unlink(node, key, rec, head, tail, tkey, gmask, prv, mask, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
    """Remove an open node whose key is `key` (A* only: needs prv). An emptied bucket keeps
    its gmask bit: the scan in `search` clears it."""
    s = _bucket(key, BUCKET_SCALE) & mask
    a = prv[node]
    b = rec[node, F_NEXT]
    if a == -1:
        head[s] = b
    else:
        rec[a, F_NEXT] = b
    if b == -1:
        tail[s] = a
        if a != -1:
            tkey[s] = _key_of(a, False, rec, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)
    else:
        prv[b] = a


@njit(**INLINE)
def _ekey(node, p, q, v, era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
    """The queue key of an entry (node and counters)."""
    if era:
        return _key(p, q, v, via_cost)
    return _octile_key(node, p, q, v, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)


@njit(**NUMBA_OPTS)
def _cpush(node, p, q, v, ly, r, c, code, key, s, pool, head, tail, tkey, gmask,
           era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
    """ERA*/RA*: insert the entry (node, p, q, v, ly, r, c, code) with `key` into the chunked
    bucket s after every entry whose key is <= key. Returns False if the pool ran out. (The
    common case, an append, is also written out in `search`.)"""
    ent = np.empty(ENTRY, dtype=np.int32)
    ent[0] = node
    ent[1] = p
    ent[2] = q
    ent[3] = v
    ent[4] = ly
    ent[5] = r
    ent[6] = c
    ent[7] = code
    t = tail[s]
    if t != -1 and tkey[s] > key:
        # keys in this bucket differ: find the first entry with a larger key, put ours there
        # and shift the rest by one slot (the tail's key, the largest, stays the tail's)
        j = head[s]
        while _ekey(pool[j * ENTRY], pool[j * ENTRY + 1], pool[j * ENTRY + 2], pool[j * ENTRY + 3],
                    era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr) <= key:
            j += 1
            if (j & CHUNK_LAST) == CHUNK_LAST:
                j = pool[j * ENTRY] << CHUNK_SHIFT
        while j != t:
            for f in range(ENTRY):
                x = pool[j * ENTRY + f]
                pool[j * ENTRY + f] = ent[f]
                ent[f] = x
            j += 1
            if (j & CHUNK_LAST) == CHUNK_LAST and j != t:
                j = pool[j * ENTRY] << CHUNK_SHIFT
    else:
        tkey[s] = key
    if t == -1 or (t & CHUNK_LAST) == CHUNK_LAST:  # a new chunk: the free list's, else a fresh one
        c = pool[0]
        if c != -1:
            pool[0] = pool[((c << CHUNK_SHIFT) + CHUNK_LAST) * ENTRY]
        else:
            c = pool[1]
            if (c + 1) * CHUNK * ENTRY > pool.shape[0]:
                return False
            pool[1] = c + 1
        if t == -1:
            head[s] = c << CHUNK_SHIFT
            gmask[s >> GROUP_SHIFT] |= U1 << np.uint64(s & GROUP_MASK)
        else:
            pool[t * ENTRY] = c
        t = c << CHUNK_SHIFT
    for f in range(ENTRY):
        pool[t * ENTRY + f] = ent[f]
    tail[s] = t + 1
    return True


# --- the search ---------------------------------------------------------------------------

def _make_search(alg: int, ib: bool):
    """The search kernel for one algorithm. `alg` is a constant of the compiled code, so the
    branches of the other algorithms fold away (one kernel for all three was measurably
    slower: more registers live in the hot loop). `ib` (ERA*/RA* only): integer buckets,
    for an integer via cost (see "Integer buckets" in the module docstring)."""

    @njit(**NUMBA_OPTS)
    def search(blocked, forbidden, shape, corner_cutting, via_cost, starts, goal, max_expansions,
               gen, mark, rec, prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit):
        """One query. Returns (status, expanded, pushed); `path_cells` then reads the path.

        shape: padded (L, R, C). starts: flat indices of the start nodes in any order,
        repeats allowed (the first occurrence counts), all free; goal: flat index.
        mark, rec: the node state (see the module docstring); prv: A*'s back links (any
        length-1 array otherwise; for ERA*/RA* the chunk pool of their queue entries, of
        `pool_size` at least); head/tail/tkey: the buckets; gmask: the occupancy
        bitmap (uint64) of each group of 2**GROUP_SHIFT buckets. inc_p/inc_q: ERA*'s
        increments by feature code and move (INC_P_CODE, INC_Q_CODE; passed in rather than read
        as globals, which numba would freeze into its on-disk cache, stale if the tables module
        changed); low_bit: LOW_BIT (the moves, and the bitmap scan in `_ctz`). (The
        kernel calls no dispatcher held in a closure variable: numba could not cache it.)
        """
        L = shape[0]
        SR = shape[2]
        SL = shape[1] * SR
        inv_sr = 1.0 / SR
        inv_sl = 1.0 / SL
        mask = head.shape[0] - 1
        has_forb = forbidden.shape[0] > 1
        has_v = L > 1
        astar = alg == ALG_ASTAR
        era = alg == ALG_ERA
        mark0 = np.int32(gen << MARK_SHIFT)
        ivia = np.int64(via_cost)  # ib: via_cost is an integer
        recf = rec.reshape(-1)  # flat views: an index is one shift and add, not a multiply
        incp = inc_p.reshape(-1)
        incq = inc_q.reshape(-1)

        delta = _offsets(SR, SL)
        _gl, gr, gc = _cell(goal, True, SL, SR, inv_sl, inv_sr)

        # buckets left non-empty by the last query (it stopped at the goal): empty them. Only
        # groups with nodes are touched, so this costs O(buckets / 64), not O(buckets)
        for g in range(gmask.shape[0]):
            if gmask[g] != 0:
                for b in range(g << GROUP_SHIFT, (g + 1) << GROUP_SHIFT):
                    head[b] = -1
                    tail[b] = -1
                gmask[g] = 0
        if not astar:
            pool = prv  # ERA*/RA*: the chunk pool of the buckets; its free list and fresh chunks
            pool[0] = -1  # (chunk 0 holds the free list's head and the next fresh chunk)
            pool[1] = 1

        # the starts: drop repeats (the first occurrence stays: its mark has the stamp),
        # then order them by h (stable); each enters the queue with key h(start), with
        # D = h(start) for ERA* (so that with several starts D orders the queue like
        # f = g + h) and g = 0 for RA*/A*
        n_in = starts.shape[0]
        ustart = np.empty(n_in, dtype=np.int64)
        ukey = np.empty(n_in, dtype=np.float64)
        up = np.empty(n_in, dtype=np.int64)
        uq = np.empty(n_in, dtype=np.int64)
        n_starts = 0
        for i in range(n_in):
            s = starts[i]
            if (mark[s] >> MARK_SHIFT) == gen:
                continue
            mark[s] = mark0  # pred = -1
            _ly, r, c = _cell(s, True, SL, SR, inv_sl, inv_sr)
            a = abs(gc - c)
            b = abs(gr - r)
            lo = min(a, b)
            hp = max(a, b) - lo
            ustart[n_starts] = s
            ukey[n_starts] = hp + lo * SQRT2
            up[n_starts] = hp
            uq[n_starts] = lo
            n_starts += 1
        if n_starts > 1:
            order = np.argsort(ukey[:n_starts], kind="mergesort")
            ustart = ustart[order]
            ukey = ukey[order]
            up = up[order]
            uq = uq[order]
        start_key = ukey
        for i in range(n_starts):
            s = ustart[i]
            if astar:
                rec[s, F_P] = 0
                rec[s, F_Q] = 0
                rec[s, F_V] = 0
            if s == goal and not astar:
                return FOUND, 0, 0
        next_start = 0
        qsize = 0
        if ib:
            for i in range(n_starts):
                if up[i] >= IKEY_LIMIT or uq[i] >= IKEY_LIMIT:
                    return RANGE, 0, 0
            cur = _ibucket(up[0], uq[0])
        else:
            cur = _bucket(start_key[0], BUCKET_SCALE)
        expanded = 0
        pushed = 0

        while True:
            # feed the starts that are due, then find the lowest non-empty bucket
            while True:
                while qsize > 0 and head[_ix(cur & mask)] == -1:
                    # the next non-empty bucket: the lowest set bit of the group's bitmap at
                    # or above cur, skipping empty groups whole (a bit may be set for an empty
                    # bucket that A*'s _unlink emptied: clear it and go on)
                    s = cur & mask
                    occ = gmask[_ix(s >> GROUP_SHIFT)] >> np.uint64(s & GROUP_MASK)
                    if astar and (occ & U1):  # a bit left set by _unlink (A* only): clear it
                        gmask[_ix(s >> GROUP_SHIFT)] &= ~(U1 << np.uint64(s & GROUP_MASK))
                        cur += 1
                        continue
                    while occ == 0:
                        cur = (cur | GROUP_MASK) + 1
                        occ = gmask[_ix((cur & mask) >> GROUP_SHIFT)]
                    cur += _ctz(occ, low_bit)
                if next_start >= n_starts:
                    break
                sk = start_key[next_start]
                if qsize > 0:
                    if astar:
                        m = _key_of(head[_ix(cur & mask)], era, rec, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)
                    else:
                        e = head[_ix(cur & mask)] * ENTRY
                        m = _ekey(pool[e], pool[e + 1], pool[e + 2], pool[e + 3], era, via_cost,
                                  gr, gc, SL, SR, inv_sl, inv_sr)
                    if _bucket(sk, FEED_SCALE) > _bucket(m, FEED_SCALE):
                        break
                if ib:
                    b = _ibucket(up[next_start], uq[next_start])
                else:
                    b = _bucket(sk, BUCKET_SCALE)
                if astar:
                    _push(ustart[next_start], sk, b & mask, rec, head, tail, tkey, gmask, prv, astar,
                          era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)
                else:
                    s = ustart[next_start]
                    ly, r, c = _cell(s, True, SL, SR, inv_sl, inv_sr)
                    if not _cpush(s, up[next_start] if era else 0, uq[next_start] if era else 0, 0,
                                  ly, r, c, _era_code(gc - c, gr - r) if era else 0,
                                  sk, b & mask, pool, head, tail, tkey, gmask,
                                  era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
                        return QUEUE_FULL, expanded, pushed
                if qsize == 0 or b < cur:
                    cur = b
                qsize += 1
                next_start += 1
            if qsize == 0:
                return NOT_FOUND, expanded, pushed

            # pop the head of bucket cur
            s = cur & mask
            if astar:
                node = head[_ix(s)]
                b = recf[_ix(node * REC_FIELDS + F_NEXT)]
                head[_ix(s)] = b
                if b == -1:
                    tail[_ix(s)] = -1
                    gmask[_ix(s >> GROUP_SHIFT)] &= ~(U1 << np.uint64(s & GROUP_MASK))
                else:
                    prv[_ix(b)] = -1
            else:
                # the next slot of the bucket's chunks; an emptied chunk joins the free list
                h = head[_ix(s)]
                e = h * ENTRY
                node = np.int64(pool[_ix(e)])
                np_ = pool[_ix(e + 1)]
                nq = pool[_ix(e + 2)]
                nv = pool[_ix(e + 3)]
                layer = np.int64(pool[_ix(e + 4)])
                r = np.int64(pool[_ix(e + 5)])
                c = np.int64(pool[_ix(e + 6)])
                code = np.int64(pool[_ix(e + 7)])
                h += 1
                if h == tail[_ix(s)]:
                    pool[_ix(((h - 1) | CHUNK_LAST) * ENTRY)] = pool[0]
                    pool[0] = (h - 1) >> CHUNK_SHIFT
                    head[_ix(s)] = -1
                    tail[_ix(s)] = -1
                    gmask[_ix(s >> GROUP_SHIFT)] &= ~(U1 << np.uint64(s & GROUP_MASK))
                elif (h & CHUNK_LAST) == CHUNK_LAST:
                    head[_ix(s)] = pool[_ix(h * ENTRY)] << CHUNK_SHIFT
                    pool[_ix(h * ENTRY)] = pool[0]
                    pool[0] = h >> CHUNK_SHIFT
                else:
                    head[_ix(s)] = h
            qsize -= 1

            if astar:
                mark[_ix(node)] |= CLOSED_BIT
                if node == goal:
                    return FOUND, expanded, pushed
            expanded += 1
            if max_expansions > 0 and expanded > max_expansions:
                return LIMIT, expanded, pushed

            if astar:
                layer, r, c = _cell(node, has_v, SL, SR, inv_sl, inv_sr)
                np_ = recf[_ix(node * REC_FIELDS + F_P)]
                nq = recf[_ix(node * REC_FIELDS + F_Q)]
                nv = recf[_ix(node * REC_FIELDS + F_V)]
                code = 0

            # the moves that lead to free cells, as bits 0..9 (written out here and in
            # weighted_search: as an inlined helper its array arguments brought reference
            # counting into the hot loop, ERA*/RA* ~10 % slower per query)
            moves = 0
            for k in range(8):
                moves |= (1 - np.int64(blocked[_ix(node + delta[k])])) << k
            if not corner_cutting:
                moves = _no_corner_cutting(moves)
            if has_v:
                if layer < L - 1 and not blocked[_ix(node + SL)]:
                    moves |= 1 << 8
                if layer > 0 and not blocked[_ix(node - SL)]:
                    moves |= 1 << 9
            if has_forb:
                moves &= ~np.int64(forbidden[_ix(node)])
            if not astar:
                # drop the neighbours already discovered: all 8 stamps are tested without a
                # branch (the marks of the blocked ones are in the same cache lines)
                seen_bits = 0
                for k in range(8):
                    seen_bits |= np.int64((mark[_ix(node + delta[k])] >> MARK_SHIFT) == gen) << k
                if moves & 0x100 and (mark[_ix(node + SL)] >> MARK_SHIFT) == gen:
                    seen_bits |= 0x100
                if moves & 0x200 and (mark[_ix(node - SL)] >> MARK_SHIFT) == gen:
                    seen_bits |= 0x200
                moves &= ~seen_bits

            while moves != 0:
                k = _tz(moves)  # the moves in increasing order
                moves &= moves - 1
                n = node + delta[_ix(k)]
                if astar:
                    mk = mark[_ix(n)]
                    seen = (mk >> MARK_SHIFT) == gen
                    if seen and (mk & CLOSED_BIT):
                        continue
                # cost counters and key of n
                v2 = nv
                if era:
                    if k < 8:
                        p2 = np_ + incp[_ix(code * 8 + k)]
                        q2 = nq + incq[_ix(code * 8 + k)]
                    else:
                        p2 = np_
                        q2 = nq
                        v2 = nv + 1
                    key = _key(p2, q2, v2, via_cost)
                    if ib:
                        kp = p2 + v2 * ivia
                        kq = q2
                else:
                    p2 = np_
                    q2 = nq
                    if k >= 8:
                        v2 += 1
                    elif k & 1:
                        q2 += 1
                    else:
                        p2 += 1
                    if astar and seen:
                        if _key(p2, q2, v2, via_cost) >= _key(recf[_ix(n * REC_FIELDS + F_P)], recf[_ix(n * REC_FIELDS + F_Q)], recf[_ix(n * REC_FIELDS + F_V)], via_cost):
                            continue
                        okey = _key_of(n, False, rec, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)
                        _unlink(n, okey, rec, head, tail, tkey, gmask, prv, mask, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)
                        qsize -= 1
                    _ly2, rr, cc = _step(layer, r, c, k)
                    a = abs(gc - cc)
                    bb = abs(gr - rr)
                    lo = min(a, bb)
                    key = _key(p2 + (max(a, bb) - lo), q2 + lo, v2, via_cost)
                    if ib:
                        kp = p2 + (max(a, bb) - lo) + v2 * ivia
                        kq = q2 + lo
                mark[_ix(n)] = mark0 | (k + 1)
                if astar:
                    recf[_ix(n * REC_FIELDS + F_P)] = p2
                    recf[_ix(n * REC_FIELDS + F_Q)] = q2
                    recf[_ix(n * REC_FIELDS + F_V)] = v2
                if n == goal and not astar:
                    return FOUND, expanded, pushed + 1
                qsize += 1
                pushed += 1
                # push n: append when its bucket is empty or the bucket's tail key is <= key
                # (written out here: the common case); otherwise _push inserts it in order
                if ib:
                    if kp >= IKEY_LIMIT or kq >= IKEY_LIMIT:
                        return RANGE, expanded, pushed
                    s = _ibucket(kp, kq) & mask
                else:
                    s = _bucket(key, BUCKET_SCALE) & mask
                t = tail[_ix(s)]
                if not astar:
                    # the entry of n: its counters, cell and feature code (computed here, off
                    # the path from one pop to the next)
                    ly2, rr, cc = _step(layer, r, c, k)
                    code2 = _era_code(gc - cc, gr - rr) if era else 0
                    # append to the bucket's last chunk (a new chunk when that one is full);
                    # keys that differ go through _cpush
                    if t != -1 and tkey[_ix(s)] > key:
                        if not _cpush(n, p2, q2, v2, ly2, rr, cc, code2, key, s, pool, head, tail, tkey, gmask,
                                      era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr):
                            return QUEUE_FULL, expanded, pushed
                        continue
                    if t == -1 or (t & CHUNK_LAST) == CHUNK_LAST:
                        ck = pool[0]  # a chunk: the free list's head, else a fresh one
                        if ck != -1:
                            pool[0] = pool[_ix(((ck << CHUNK_SHIFT) + CHUNK_LAST) * ENTRY)]
                        else:
                            ck = pool[1]
                            if (ck + 1) * CHUNK * ENTRY > pool.shape[0]:
                                return QUEUE_FULL, expanded, pushed
                            pool[1] = ck + 1
                        if t == -1:
                            head[_ix(s)] = ck << CHUNK_SHIFT
                            gmask[_ix(s >> GROUP_SHIFT)] |= U1 << np.uint64(s & GROUP_MASK)
                        else:
                            pool[_ix(t * ENTRY)] = ck
                        t = ck << CHUNK_SHIFT
                    e = t * ENTRY
                    pool[_ix(e)] = n
                    pool[_ix(e + 1)] = p2
                    pool[_ix(e + 2)] = q2
                    pool[_ix(e + 3)] = v2
                    pool[_ix(e + 4)] = ly2
                    pool[_ix(e + 5)] = rr
                    pool[_ix(e + 6)] = cc
                    pool[_ix(e + 7)] = code2
                    tail[_ix(s)] = t + 1
                    tkey[_ix(s)] = key
                    continue
                if t != -1 and tkey[_ix(s)] > key:
                    _push(n, key, s, rec, head, tail, tkey, gmask, prv, astar,
                          era, via_cost, gr, gc, SL, SR, inv_sl, inv_sr)
                    continue
                if t == -1:
                    head[_ix(s)] = n
                    gmask[_ix(s >> GROUP_SHIFT)] |= U1 << np.uint64(s & GROUP_MASK)
                else:
                    recf[_ix(t * REC_FIELDS + F_NEXT)] = n
                recf[_ix(n * REC_FIELDS + F_NEXT)] = -1
                if astar:
                    prv[_ix(n)] = t
                tail[_ix(s)] = n
                tkey[_ix(s)] = key

    return search


SEARCH = {ALG_ERA: _make_search(ALG_ERA, True), ALG_RA: _make_search(ALG_RA, True),
          ALG_ASTAR: _make_search(ALG_ASTAR, False)}
"""SEARCH[alg](blocked, forbidden, shape, ...): one query, see `_make_search`. ERA* and RA*
use integer buckets: give them an integer via cost (or a 2-D grid), and rerun a query that
returns RANGE with `SEARCH_FLOAT`."""
SEARCH_FLOAT = {ALG_ERA: _make_search(ALG_ERA, False), ALG_RA: _make_search(ALG_RA, False)}
"""ERA* and RA* with float buckets: any via cost, any key."""



@njit(**NUMBA_OPTS)
def _step_back(n, k, SR, SL):
    if k < 8:
        return n - (DR[k] * SR + DC[k])
    if k == 8:
        return n - SL
    return n + SL


@njit(**INLINE)
def _path_count(mark, goal, shape):
    """(nodes, orth, diag, vias) of the path that ends at goal (the predecessors in `mark`)."""
    SR = shape[2]
    SL = shape[1] * shape[2]
    n = goal
    count = 1
    orth = 0
    diag = 0
    vias = 0
    k = (mark[n] & 15) - 1
    while k != -1:
        if k >= 8:
            vias += 1
        elif k & 1:
            diag += 1
        else:
            orth += 1
        n = _step_back(n, k, SR, SL)
        k = (mark[n] & 15) - 1
        count += 1
    return count, orth, diag, vias


@njit(**INLINE)
def _path_fill(mark, goal, shape, out):
    """Write the path that ends at goal into out (nodes, ndim), unpadded, start first."""
    SR = shape[2]
    SL = shape[1] * shape[2]
    ndim = out.shape[1]
    n = goal
    i = out.shape[0] - 1
    while True:
        layer = n // SL
        t = n - layer * SL
        r = t // SR
        if ndim == 3:
            out[i, 0] = layer
        out[i, ndim - 2] = r - 1
        out[i, ndim - 1] = t - r * SR - 1
        k = (mark[n] & 15) - 1
        if k == -1:
            break
        n = _step_back(n, k, SR, SL)
        i -= 1


@njit(**NUMBA_OPTS)
def path_cells(mark, goal, shape, ndim):
    """The path that ends at goal, walking the predecessors in `mark`: (cells, orth, diag,
    vias), cells (n, ndim) unpadded from start to goal ((row, col) for ndim 2, else
    (layer, row, col)), and its counts of orthogonal, diagonal and via moves."""
    count, orth, diag, vias = _path_count(mark, goal, shape)
    out = np.empty((count, ndim), dtype=np.int64)
    _path_fill(mark, goal, shape, out)
    return out, orth, diag, vias


@njit(**NUMBA_OPTS)
def path_fill(mark, goal, shape, out):
    """The cells of the path that ends at goal into `out`, of `find_era`'s node count and ndim
    columns (as `path_cells` gives them): the array is allocated by the caller, which is
    cheaper than numba's boxing of an array it returns (~1 us against ~0.5)."""
    _path_fill(mark, goal, shape, out)


@njit(**NUMBA_OPTS)
def flat_cells(cells, shape, blocked):
    """Padded flat indices of (n, d) cells (d = 2: row, col on layer 0; d = 3: layer, row,
    col), and whether all are inside the grid and free (if not, the indices are invalid)."""
    L = shape[0]
    R = shape[1] - 2
    C = shape[2] - 2
    n = cells.shape[0]
    d = cells.shape[1]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        layer = cells[i, 0] if d == 3 else 0
        r = cells[i, d - 2]
        c = cells[i, d - 1]
        if layer < 0 or layer >= L or r < 0 or r >= R or c < 0 or c >= C:
            return out, False
        f = (layer * (R + 2) + r + 1) * (C + 2) + c + 1
        if blocked[f]:
            return out, False
        out[i] = f
    return out, True

# --- one query and its path in one call (`Searcher.find`'s common case) --------------------
#
# `Searcher.find` calls these and `path_fill` instead of SEARCH[alg] then `path_cells`: the
# kernel call also counts the path's nodes, so that `find` allocates the cells (numba's
# boxing of a returned array costs ~1 us, np.empty ~0.3) and `path_fill` writes them. Same
# kernel, same results. The arguments that change
# per query come first (goal, max_expansions, gen, corner_cutting, starts), so `find` passes
# the rest as one prebuilt tuple. The start and goal cells must be inside the grid; a blocked
# one returns BLOCKED before anything is written (then `find` validates again and raises).
# One function per algorithm, each calling its kernel as a global: a kernel held in a
# closure variable would keep numba from caching the caller.

BLOCKED = 8  # a start or the goal is a blocked cell: nothing was searched

_SEARCH_ERA = SEARCH[ALG_ERA]
_SEARCH_RA = SEARCH[ALG_RA]
_SEARCH_ASTAR = SEARCH[ALG_ASTAR]


@njit(**INLINE)
def _any_blocked(blocked, starts, goal):
    if blocked[_ix(goal)]:
        return True
    for i in range(starts.shape[0]):
        if blocked[_ix(starts[i])]:
            return True
    return False


# find_era, find_ra and find_astar are written out, not made by a factory as `_make_search`
# makes the kernels: the kernel they call would then be a dispatcher in a closure variable,
# which numba cannot cache (module globals it can).
@njit(**NUMBA_OPTS)
def find_era(goal, max_expansions, gen, corner_cutting, starts, blocked, forbidden, shape, via_cost,
             mark, rec, prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit):
    """SEARCH[ALG_ERA] and, if found, the path's node count and its orthogonal, diagonal and
    via moves: (status, expanded, nodes, orth, diag, vias) (the counts 0 unless FOUND);
    `path_fill` then writes the cells."""
    if _any_blocked(blocked, starts, goal):
        return BLOCKED, 0, 0, 0, 0, 0
    status, expanded, _pushed = _SEARCH_ERA(blocked, forbidden, shape, corner_cutting, via_cost, starts, goal,
                                            max_expansions, gen, mark, rec, prv, head, tail, tkey, gmask,
                                            inc_p, inc_q, low_bit)
    if status != FOUND:
        return status, expanded, 0, 0, 0, 0
    count, orth, diag, vias = _path_count(mark, goal, shape)
    return status, expanded, count, orth, diag, vias


@njit(**NUMBA_OPTS)
def find_ra(goal, max_expansions, gen, corner_cutting, starts, blocked, forbidden, shape, via_cost,
            mark, rec, prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit):
    """`find_era` for RA*."""
    if _any_blocked(blocked, starts, goal):
        return BLOCKED, 0, 0, 0, 0, 0
    status, expanded, _pushed = _SEARCH_RA(blocked, forbidden, shape, corner_cutting, via_cost, starts, goal,
                                           max_expansions, gen, mark, rec, prv, head, tail, tkey, gmask,
                                           inc_p, inc_q, low_bit)
    if status != FOUND:
        return status, expanded, 0, 0, 0, 0
    count, orth, diag, vias = _path_count(mark, goal, shape)
    return status, expanded, count, orth, diag, vias


@njit(**NUMBA_OPTS)
def find_astar(goal, max_expansions, gen, corner_cutting, starts, blocked, forbidden, shape, via_cost,
               mark, rec, prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit):
    """`find_era` for A*."""
    if _any_blocked(blocked, starts, goal):
        return BLOCKED, 0, 0, 0, 0, 0
    status, expanded, _pushed = _SEARCH_ASTAR(blocked, forbidden, shape, corner_cutting, via_cost, starts, goal,
                                              max_expansions, gen, mark, rec, prv, head, tail, tkey, gmask,
                                              inc_p, inc_q, low_bit)
    if status != FOUND:
        return status, expanded, 0, 0, 0, 0
    count, orth, diag, vias = _path_count(mark, goal, shape)
    return status, expanded, count, orth, diag, vias


FIND = {_SEARCH_ERA: find_era, _SEARCH_RA: find_ra, _SEARCH_ASTAR: find_astar}
"""The one-call version of each SEARCH kernel (the float-bucket kernels have none)."""


# --- weighted A* / Dijkstra ---------------------------------------------------------------
#
# Costs. A path costs a + b*sqrt(2) + v*via_cost with integer counters (rec's p, q, v):
# a = the orthogonal moves times their layer's multiplier + the integer per-pair via costs +
# the node penalties, b = the diagonal moves times their multiplier, v = the vias (priced at
# the float `via_cost`, 0 when per-pair integer via costs are given). The heuristic is the
# octile distance to the goals' bounding box times `hmul`, the smallest planar multiplier
# (hmul = 0: Dijkstra), so f = (a + ha) + (b + hb)*sqrt(2) + v*via_cost with integer ha, hb.
# Exactness: for integers A, B >= 0 with A + B*sqrt(2) <= M, two distinct values differ by
# at least 1/(2M) (|dA^2 - 2 dB^2| >= 1 and |dA - dB*sqrt(2)| <= 2M) while each float key is
# within 3 * 2**-53 * M of its value; below KEY_LIMIT = 2**24 that error is 2.7x below half
# the gap, so comparing float keys is comparing exact costs (as in the unit-cost kernels,
# exactly so for integer via costs). A key above KEY_LIMIT stops the query (OVERFLOW).
#
# Queue. A 4-ary min-heap in two preallocated arrays (the key; the tie order and the node
# packed into one int64), with lazy deletion: a node whose cost improves is pushed again and its older entry, which has
# a larger key, is skipped when it comes up (the node is closed by then: the heuristic is
# consistent). Ties on the key go to the entry pushed last (deterministic, and on a grid it
# reaches the goal with fewer expansions than FIFO). A full heap stops the query (HEAP_FULL);
# the caller grows the heap and runs the query again.

HEAP_FULL = 3
OVERFLOW = 4  # a key above KEY_LIMIT: the float keys could no longer be compared exactly
BAD_PENALTY = 5  # a negative node penalty was read
KEY_LIMIT = 2.0**24
SEQ_LIMIT = 2**31 - 1  # pushes per query (the tie order takes the upper 31 bits of a heap value)
NODE_MASK = 2**32 - 1  # nodes per grid (the lower 32 bits)


@njit(**NUMBA_OPTS)
def weighted_search(blocked, forbidden, shape, corner_cutting, via_cost, starts, goals, gbox, hmul,
                    inc_a, inc_b, ban, penalty, has_pen, max_expansions,
                    gen, mark, rec, hkey, hval, low_bit):
    """One weighted A* query (Dijkstra for hmul = 0). Returns (status, expanded, pushed, goal):
    goal is the padded flat index of the goal reached (`path_cells` reads the path, rec[goal]
    its counters), -1 if none.

    shape: padded (L, R, C). starts: flat indices (repeats allowed, all free); goals: sorted
    flat indices of the goal cells (free); gbox: their bounding box (r0, r1, c0, c1), padded.
    inc_a/inc_b: int64 (L * 10,) integer cost counters added by move k out of layer l at
    l * 10 + k (planar: multiplier to a for orthogonal, to b for diagonal; vias: the pair's
    integer cost to a); ban: int64 (L,) bit mask of the moves banned on each layer.
    penalty: the unpadded (L * (R-2) * (C-2),) node penalties (uint8/uint16/int32, read only if
    has_pen), added to a when a node is entered. mark, rec: the node state of the module
    docstring (rec's next field unused); hkey/hval: the heap's keys and (tie << 32 | node), of
    any equal length.
    """
    L = shape[0]
    SR = shape[2]
    SL = shape[1] * SR
    UC = SR - 2
    UL = (shape[1] - 2) * UC
    inv_sr = 1.0 / SR
    inv_sl = 1.0 / SL
    has_forb = forbidden.shape[0] > 1
    has_v = L > 1
    cap = hkey.shape[0]
    ngoals = goals.shape[0]
    goal0 = goals[0]
    gr0 = gbox[0]
    gr1 = gbox[1]
    gc0 = gbox[2]
    gc1 = gbox[3]
    mark0 = np.int32(gen << MARK_SHIFT)
    recf = rec.reshape(-1)

    # `_offsets` of both grids in one loop (as two `_offsets` calls, the compiled kernel
    # differed beyond this: median 1.005x per query against 0.997x for this loop, interleaved)
    delta = np.empty(10, dtype=np.int64)
    udelta = np.empty(10, dtype=np.int64)  # the same moves in the unpadded penalty array
    for k in range(8):
        delta[k] = DR[k] * SR + DC[k]
        udelta[k] = DR[k] * UC + DC[k]
    delta[8] = SL
    delta[9] = -SL
    udelta[8] = UL
    udelta[9] = -UL

    size = 0
    seq = 0
    pushed = 0
    expanded = 0
    for i in range(starts.shape[0]):
        s = starts[i]
        if (mark[s] >> MARK_SHIFT) == gen:
            continue
        mark[s] = mark0  # pred = -1
        recf[_ix(s * REC_FIELDS + F_P)] = 0
        recf[_ix(s * REC_FIELDS + F_Q)] = 0
        recf[_ix(s * REC_FIELDS + F_V)] = 0
        _ly, r, c = _cell(s, True, SL, SR, inv_sl, inv_sr)
        dy = max(gr0 - r, r - gr1, 0)
        dx = max(gc0 - c, c - gc1, 0)
        lo = min(dx, dy)
        key = np.float64(hmul * (max(dx, dy) - lo)) + (hmul * lo) * SQRT2
        if key > KEY_LIMIT:
            return OVERFLOW, expanded, pushed, s
        if size == cap:
            return HEAP_FULL, expanded, pushed, -1
        # sift (key, val) up from the bottom: smaller key first, on equal keys smaller val
        # (the later push: val = (SEQ_LIMIT - seq) << 32 | node)
        val = ((SEQ_LIMIT - seq) << 32) | s
        j = size
        size += 1
        while j > 0:
            pa = (j - 1) >> 2
            if hkey[pa] < key or (hkey[pa] == key and hval[pa] < val):
                break
            hkey[j] = hkey[pa]
            hval[j] = hval[pa]
            j = pa
        hkey[j] = key
        hval[j] = val
        seq += 1

    while size > 0:
        node = hval[0] & NODE_MASK
        # pop the root: sift the last entry down from the top (4 children a node)
        size -= 1
        if size > 0:
            lk = hkey[size]
            lv = hval[size]
            j = 0
            while True:
                ch = 4 * j + 1
                if ch >= size:
                    break
                bk = hkey[ch]
                bv = hval[ch]
                end = min(ch + 4, size)
                for c2 in range(ch + 1, end):
                    k2 = hkey[c2]
                    if k2 < bk or (k2 == bk and hval[c2] < bv):
                        bk = k2
                        bv = hval[c2]
                        ch = c2
                if lk < bk or (lk == bk and lv < bv):
                    break
                hkey[j] = bk
                hval[j] = bv
                j = ch
            hkey[j] = lk
            hval[j] = lv
        mk = mark[_ix(node)]
        if mk & CLOSED_BIT:
            continue  # an older entry of a node already expanded
        mark[_ix(node)] = mk | CLOSED_BIT
        if ngoals == 1:
            if node == goal0:
                return FOUND, expanded, pushed, node
        else:
            gi = np.searchsorted(goals, node)
            if gi < ngoals and goals[gi] == node:
                return FOUND, expanded, pushed, node
        expanded += 1
        if max_expansions > 0 and expanded > max_expansions:
            return LIMIT, expanded, pushed, -1

        layer, r, c = _cell(node, has_v, SL, SR, inv_sl, inv_sr)
        un = layer * UL + (r - 1) * UC + (c - 1)  # the node in the unpadded penalty array
        na = recf[_ix(node * REC_FIELDS + F_P)]
        nb = recf[_ix(node * REC_FIELDS + F_Q)]
        nv = recf[_ix(node * REC_FIELDS + F_V)]

        moves = 0
        for k in range(8):
            moves |= (1 - np.int64(blocked[_ix(node + delta[k])])) << k
        if not corner_cutting:
            moves = _no_corner_cutting(moves)
        if has_v:
            if layer < L - 1 and not blocked[_ix(node + SL)]:
                moves |= 1 << 8
            if layer > 0 and not blocked[_ix(node - SL)]:
                moves |= 1 << 9
        if has_forb:
            moves &= ~np.int64(forbidden[_ix(node)])
        moves &= ~ban[_ix(layer)]
        base = layer * 10

        while moves != 0:
            k = np.int64(low_bit[_ix(moves)])
            moves &= moves - 1
            n = node + delta[_ix(k)]
            mn = mark[_ix(n)]
            seen = (mn >> MARK_SHIFT) == gen
            if seen and (mn & CLOSED_BIT):
                continue
            a2 = na + inc_a[_ix(base + k)]
            b2 = nb + inc_b[_ix(base + k)]
            v2 = nv
            _ly2, rr, cc = _step(layer, r, c, k)
            if k >= 8:
                v2 += 1
            if has_pen:
                pen = penalty[_ix(un + udelta[_ix(k)])]
                if pen < 0:
                    return BAD_PENALTY, expanded, pushed, n
                a2 += np.int64(pen)
            if seen:
                # keep the first of equal costs: replace only a strictly cheaper one
                if (a2 + v2 * via_cost) + b2 * SQRT2 >= (recf[_ix(n * REC_FIELDS + F_P)] + recf[_ix(n * REC_FIELDS + F_V)] * via_cost) + recf[_ix(n * REC_FIELDS + F_Q)] * SQRT2:
                    continue
            dy = max(gr0 - rr, rr - gr1, 0)
            dx = max(gc0 - cc, cc - gc1, 0)
            lo = min(dx, dy)
            key = np.float64(a2 + hmul * (max(dx, dy) - lo) + v2 * via_cost) + (b2 + hmul * lo) * SQRT2
            if key > KEY_LIMIT:
                return OVERFLOW, expanded, pushed, n
            if size == cap:
                return HEAP_FULL, expanded, pushed, -1
            mark[_ix(n)] = mark0 | (k + 1)
            recf[_ix(n * REC_FIELDS + F_P)] = a2
            recf[_ix(n * REC_FIELDS + F_Q)] = b2
            recf[_ix(n * REC_FIELDS + F_V)] = v2
            pushed += 1
            if seq >= SEQ_LIMIT:
                return OVERFLOW, expanded, pushed, n
            val = ((SEQ_LIMIT - seq) << 32) | n
            j = size
            size += 1
            while j > 0:
                pa = (j - 1) >> 2
                if hkey[pa] < key or (hkey[pa] == key and hval[pa] < val):
                    break
                hkey[j] = hkey[pa]
                hval[j] = hval[pa]
                j = pa
            hkey[j] = key
            hval[j] = val
            seq += 1
    return NOT_FOUND, expanded, pushed, -1
