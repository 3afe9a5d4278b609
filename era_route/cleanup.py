"""Path clean-up: recover most of ERA*'s extra length, and remove needless bends.

`cleanup_cells(cells, searcher)` takes a path found on `searcher`'s grid and returns a path
with the same two end nodes that is legal under the searcher's current rules (its
`blocked`, its forbidden-move masks, its corner-cutting policy) and never costs more
(length + vias * via_cost). Work is proportional to the path, never to the grid (see
docs/algorithm.md, "Clean-up"):

1. **Straightening** (`straighten`, the default): on each planar run (vias stay where they
   are), from node i the farthest path node j that i "sees" (a one-bend octile shape from
   i to j, diagonal then straight or straight then diagonal, is legal under the same
   rules) is found by galloping and bisection, and the piece i..j is replaced by that
   shape when it is shorter, or as long with fewer bends (the moves on either side
   counted). Loops (a node visited twice) are then cut out. Repeated while it shortens,
   up to `passes` times; a later pass rescans only round the last pass's replacements.
2. **Corridor search** (`tube_search`, optional, `radius` > 0): exact A* (the `kernels`
   A*) restricted to the free nodes within Chebyshev distance `radius` of the path on the
   path's own layer (the "tube"), then straightening again. The path lies in the tube, so
   the result is never longer. Vias are possible only where the tube has nodes on two
   layers at one position, near the path's own layer changes. Measured, it adds little
   after straightening at a high price (docs/benchmark.md), so it is off by default.

Both reuse the searcher's node state (`mark`, `rec`) with fresh generation stamps, so
nothing proportional to the grid is cleared or allocated. Kernels are pure array
functions in the style of `era_route.kernels` (padded flat indices, moves numbered as in
`era_route.grid`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from . import kernels as K
from .errors import SearchError

if TYPE_CHECKING:  # pragma: no cover
    from .search import Searcher

NUMBA_OPTS = K.NUMBA_OPTS
INLINE = K.INLINE
SQRT2 = math.sqrt(2.0)
MARK_SHIFT = K.MARK_SHIFT
CLOSED_BIT = K.CLOSED_BIT
DR = K.DR
DC = K.DC
COST_TOL = 1e-9  # distinct path costs differ by far more (see kernels.py, "Costs, held exactly")

DEFAULT_PASSES = 2  # straightening passes (the second gains much, more gain little)
DEFAULT_WINDOW = 0  # longest shortcut in path steps; 0 = no limit
DEFAULT_RADIUS = 0  # corridor search radius; 0 = off
BACK_BENDS = 3  # a later pass rescans from this many bends before each replacement
GENS = 3  # generation stamps a clean-up uses: tube, tube search, loop removal


# --- checks -------------------------------------------------------------------------------

@njit(**INLINE)
def _move_of(a, b, SR, SL):
    """Move number k (0..9) from flat node a to flat node b, or -1 if they are not adjacent."""
    d = b - a
    if d == 1:
        return 0
    if d == SR + 1:
        return 1
    if d == SR:
        return 2
    if d == SR - 1:
        return 3
    if d == -1:
        return 4
    if d == -SR - 1:
        return 5
    if d == -SR:
        return 6
    if d == 1 - SR:
        return 7
    if d == SL:
        return 8
    if d == -SL:
        return 9
    return -1


@njit(**NUMBA_OPTS)
def check_flat_path(blocked, forbidden, shape, corner_cutting, flat):
    """-1 if the flat nodes (all inside the grid) form a legal path (every node free, every
    step a legal move), else the index of the first bad node (a blocked node, or the node
    a bad step leaves)."""
    SR = shape[2]
    SL = shape[1] * SR
    has_forb = forbidden.shape[0] > 1
    n = flat.shape[0]
    for i in range(n):
        if blocked[flat[i]]:
            return i
    for i in range(n - 1):
        node = flat[i]
        k = _move_of(node, flat[i + 1], SR, SL)
        if k < 0:
            return i
        # the target is free and inside the grid (so a via's layer exists): left are the
        # corner rule and the forbidden bit
        if (k & 1) == 1 and k < 8 and not corner_cutting:
            if blocked[node + DR[k] * SR] or blocked[node + DC[k]]:
                return i
        if has_forb and (forbidden[node] & (np.uint16(1) << np.uint16(k))):
            return i
    return -1


@njit(**NUMBA_OPTS)
def flat_metrics(flat, SR, SL):
    """(orthogonal, diagonal, via) move counts of a contiguous flat path."""
    orth = 0
    diag = 0
    vias = 0
    for i in range(flat.shape[0] - 1):
        d = flat[i + 1] - flat[i]
        if d == SL or d == -SL:
            vias += 1
        elif d == 1 or d == -1 or d == SR or d == -SR:
            orth += 1
        else:
            diag += 1
    return orth, diag, vias


# --- 1. the corridor search ---------------------------------------------------------------

_ASTAR = K.SEARCH[K.ALG_ASTAR]  # the exact A* kernel, run inside the tube


@njit(**NUMBA_OPTS)
def tube_fence(blocked, shape, flat, radius, gen, mark):
    """Stamp the tube (the free nodes within Chebyshev distance `radius` of a path node, on
    that node's layer) with generation `gen` in `mark`, then block every free node outside
    the tube that a tube node could step to (planar or via): the fence that keeps a search
    inside. Returns the fenced nodes (the caller unblocks them) and the tube size."""
    L = shape[0]
    R2 = shape[1]
    SR = shape[2]
    SL = R2 * SR
    t_tube = np.int32(gen << MARK_SHIFT)
    n = flat.shape[0]
    w = 2 * radius + 1
    tube = np.empty(n * w * w, dtype=np.int64)
    count = 0
    for i in range(n):
        f = flat[i]
        layer = f // SL
        t = f - layer * SL
        r = t // SR
        c = t - r * SR
        r0 = max(r - radius, 1)
        r1 = min(r + radius, R2 - 2)
        c0 = max(c - radius, 1)
        c1 = min(c + radius, SR - 2)
        for rr in range(r0, r1 + 1):
            base = layer * SL + rr * SR
            for cc in range(c0, c1 + 1):
                m = base + cc
                if not blocked[m] and (mark[m] >> MARK_SHIFT) != gen:
                    mark[m] = t_tube
                    tube[count] = m
                    count += 1
    fence = np.empty(10 * count, dtype=np.int64)
    nf = 0
    for i in range(count):
        m = tube[i]
        for k in range(8):
            x = m + DR[k] * SR + DC[k]
            if not blocked[x] and (mark[x] >> MARK_SHIFT) != gen:
                blocked[x] = True
                fence[nf] = x
                nf += 1
        if L > 1:
            layer = m // SL
            if layer < L - 1:
                x = m + SL
                if not blocked[x] and (mark[x] >> MARK_SHIFT) != gen:
                    blocked[x] = True
                    fence[nf] = x
                    nf += 1
            if layer > 0:
                x = m - SL
                if not blocked[x] and (mark[x] >> MARK_SHIFT) != gen:
                    blocked[x] = True
                    fence[nf] = x
                    nf += 1
    return fence[:nf], count


@njit(**NUMBA_OPTS)
def tube_search(blocked, forbidden, shape, corner_cutting, via_cost, flat, radius, gen, mark, rec,
                prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit):
    """Exact A* (the `kernels` A*) from flat[0] to flat[-1] inside the tube of `radius` round
    the path: the tube is stamped with gen, fenced (`tube_fence`), searched with stamp
    gen + 1 and unfenced. A fence node blocks a diagonal along the tube's edge that it
    would corner-cut: the search only gets stricter, so its path is legal on the real grid.
    Returns (found, expanded); the path is then read with `path_flat(mark, flat[-1], ...)`."""
    fence, _count = tube_fence(blocked, shape, flat, radius, gen, mark)
    starts = flat[:1]
    status, expanded, _pushed = _ASTAR(blocked, forbidden, shape, corner_cutting, via_cost, starts,
                                       flat[flat.shape[0] - 1], 0, gen + 1, mark, rec, prv, head, tail,
                                       tkey, gmask, inc_p, inc_q, low_bit)
    for i in range(fence.shape[0]):
        blocked[fence[i]] = False
    return status == K.FOUND, expanded


@njit(**NUMBA_OPTS)
def path_flat(mark, goal, SR, SL):
    """The flat nodes of the path that ends at goal, from its start (pred -1)."""
    n = goal
    count = 1
    k = (mark[n] & 15) - 1
    while k != -1:
        n = n - _delta(k, SR, SL)
        k = (mark[n] & 15) - 1
        count += 1
    out = np.empty(count, dtype=np.int64)
    n = goal
    for i in range(count - 1, -1, -1):
        out[i] = n
        k = (mark[n] & 15) - 1
        if k != -1:
            n = n - _delta(k, SR, SL)
    return out


@njit(**INLINE)
def _delta(k, SR, SL):
    if k == 8:
        return SL
    if k == 9:
        return -SL
    return DR[k] * SR + DC[k]


# --- 2. straightening ---------------------------------------------------------------------

@njit(**INLINE)
def _sign(x):
    return np.int64(x > 0) - np.int64(x < 0)


@njit(**INLINE)
def _dir(dr, dc):
    """Planar move number of a unit step (dr, dc) (not both 0)."""
    if dr == 0:
        return 0 if dc > 0 else 4
    if dc == 0:
        return 2 if dr > 0 else 6
    if dr > 0:
        return 1 if dc > 0 else 3
    return 7 if dc > 0 else 5


@njit(**INLINE)
def _run_free(blocked, forbidden, has_forb, corner_cutting, node, k, cnt, SR):
    """Whether cnt planar moves k in a row from `node` are legal; (ok, end node)."""
    dr = DR[k]
    dc = DC[k]
    step = dr * SR + dc
    diag_check = (k & 1) == 1 and not corner_cutting
    c1 = dr * SR
    bit = np.uint16(1) << np.uint16(k)
    for _ in range(cnt):
        if blocked[node + step]:
            return False, node
        if diag_check and (blocked[node + c1] or blocked[node + dc]):
            return False, node
        if has_forb and (forbidden[node] & bit):
            return False, node
        node += step
    return True, node


@njit(**NUMBA_OPTS)
def _shape_dirs(dr, dc):
    """(diagonal steps, straight steps, diagonal move, straight move) of the one-bend octile
    shape covering (dr, dc)."""
    ar = abs(dr)
    ac = abs(dc)
    nd = min(ar, ac)
    ns = max(ar, ac) - nd
    kd = _dir(_sign(dr), _sign(dc)) if nd > 0 else 0
    if ar > ac:
        ks = _dir(_sign(dr), 0)
    else:
        ks = _dir(0, _sign(dc))
    return nd, ns, kd, ks


@njit(**NUMBA_OPTS)
def _shape_free(blocked, forbidden, has_forb, corner_cutting, a, dr, dc, diag_first, SR, SL, L):
    """Whether the one-bend octile shape from flat node a by (dr, dc) is a legal path:
    min(|dr|, |dc|) diagonal steps and the rest straight, diagonal first or straight first."""
    nd, ns, kd, ks = _shape_dirs(dr, dc)
    if diag_first:
        ok, node = _run_free(blocked, forbidden, has_forb, corner_cutting, a, kd, nd, SR)
        if not ok:
            return False
        ok, node = _run_free(blocked, forbidden, has_forb, corner_cutting, node, ks, ns, SR)
        return ok
    ok, node = _run_free(blocked, forbidden, has_forb, corner_cutting, a, ks, ns, SR)
    if not ok:
        return False
    ok, node = _run_free(blocked, forbidden, has_forb, corner_cutting, node, kd, nd, SR)
    return ok


@njit(**NUMBA_OPTS)
def _emit_shape(out, m, a, dr, dc, diag_first, SR):
    """Append the nodes of the shape from a by (dr, dc), a itself excluded; returns new m."""
    nd, ns, kd, ks = _shape_dirs(dr, dc)
    node = a
    for part in range(2):
        first = (part == 0) == diag_first
        k = kd if first else ks
        cnt = nd if first else ns
        step = DR[k] * SR + DC[k]
        for _ in range(cnt):
            node += step
            out[m] = node
            m += 1
    return m


@njit(**INLINE)
def _shape_moves(dr, dc):
    """(diagonal move or -1, straight move or -1) of the one-bend shapes by (dr, dc)."""
    ar = abs(dr)
    ac = abs(dc)
    kd = _dir(_sign(dr), _sign(dc)) if min(ar, ac) > 0 else -1
    if ar > ac:
        ks = _dir(_sign(dr), 0)
    elif ac > ar:
        ks = _dir(0, _sign(dc))
    else:
        ks = -1
    return kd, ks


@njit(**NUMBA_OPTS)
def _visible(blocked, forbidden, has_forb, corner_cutting, a, dr, dc, SR, SL, L):
    """Whether some one-bend octile shape from flat node a by (dr, dc) is legal."""
    if _shape_free(blocked, forbidden, has_forb, corner_cutting, a, dr, dc, True, SR, SL, L):
        return True
    if dr == 0 or dc == 0 or dr == dc or dr == -dc:
        return False  # only one shape
    return _shape_free(blocked, forbidden, has_forb, corner_cutting, a, dr, dc, False, SR, SL, L)


@njit(**INLINE)
def _tight(dr, dc, orth, diag):
    """Whether a planar piece by (dr, dc) with orth + diag moves is as short as the octile
    distance of its ends (then no shape between two of its nodes is shorter)."""
    dr = abs(dr)
    dc = abs(dc)
    lo = min(dr, dc)
    return orth == max(dr, dc) - lo and diag == lo


@njit(**NUMBA_OPTS)
def straighten(blocked, forbidden, shape, corner_cutting, flat, window, active):
    """One greedy pass over the planar runs of a legal flat path. From node i, the farthest
    node j (j - i <= window, same planar run) that i "sees" (some one-bend octile shape
    from i to j is legal) is found by galloping then bisection; the piece i..j is replaced
    by the shape if that is shorter, or as long with fewer bends (the moves into i and out
    of j counted). Visibility is not monotone along the path, so a farther shortcut can be
    missed, never an illegal one taken. O(n log window) shape checks. Only nodes i with
    active[i] start a scan (an empty `active`: all). Returns (new flat path, number of
    replacements, fresh: 1 for each node of the new path that a shape put there)."""
    L = shape[0]
    SR = shape[2]
    SL = shape[1] * SR
    has_forb = forbidden.shape[0] > 1
    n = flat.shape[0]
    mv = np.empty(max(n - 1, 1), dtype=np.int64)
    po = np.zeros(n, dtype=np.int64)  # orthogonal moves before node t
    pd = np.zeros(n, dtype=np.int64)  # diagonal moves before node t
    pb = np.zeros(n, dtype=np.int64)  # bends at nodes 1..t
    for t in range(n - 1):
        k = _move_of(flat[t], flat[t + 1], SR, SL)
        mv[t] = k
        po[t + 1] = po[t] + (1 if (k < 8 and not (k & 1)) else 0)
        pd[t + 1] = pd[t] + (1 if (k < 8 and (k & 1)) else 0)
        if t >= 1:
            pb[t] = pb[t - 1] + (1 if mv[t - 1] != k else 0)
    if n >= 2:
        pb[n - 1] = pb[n - 2]
    rows = np.empty(n, dtype=np.int64)  # (padded) row and column of each node
    cols = np.empty(n, dtype=np.int64)
    inv_sl = 1.0 / SL
    inv_sr = 1.0 / SR
    for t in range(n):
        x = flat[t] - K._div(flat[t], inv_sl) * SL
        rows[t] = K._div(x, inv_sr)
        cols[t] = x - rows[t] * SR
    run_end = np.empty(n, dtype=np.int64)  # the last node of i's planar run
    run_end[n - 1] = n - 1
    for t in range(n - 2, -1, -1):
        run_end[t] = t if mv[t] >= 8 else run_end[t + 1]

    out = np.empty(n, dtype=np.int64)  # a shape never has more steps than its piece
    fresh = np.zeros(n, dtype=np.uint8)
    out[0] = flat[0]
    m = 1
    changed = 0
    all_active = active.shape[0] == 0
    i = 0
    while i < n - 1:
        jmax = min(run_end[i], i + window)
        if mv[i] >= 8 or jmax <= i + 1 or not (all_active or active[i]):
            out[m] = flat[i + 1]
            m += 1
            i += 1
            continue
        a = flat[i]
        # gallop: i sees i + 1 (the path's own step); try i + 2, i + 3, i + 5, i + 9, ...
        lo = i + 1
        hi = -1
        step = 1
        while lo < jmax:
            j = min(lo + step, jmax)
            if _visible(blocked, forbidden, has_forb, corner_cutting, a, rows[j] - rows[i], cols[j] - cols[i],
                        SR, SL, L):
                lo = j
                step *= 2
            else:
                hi = j
                break
        if hi > 0 and not _tight(rows[hi] - rows[i], cols[hi] - cols[i], po[hi] - po[i], pd[hi] - pd[i]):
            # bisect only if some j < hi could be reached by a shorter shape: a piece that
            # is as long as the octile distance of its ends has only tight sub-pieces
            while hi - lo > 1:
                mid = (lo + hi) >> 1
                if _visible(blocked, forbidden, has_forb, corner_cutting, a, rows[mid] - rows[i],
                            cols[mid] - cols[i], SR, SL, L):
                    lo = mid
                else:
                    hi = mid
        j = lo
        # the piece i..j against the shapes
        prev_k = _move_of(out[m - 2], out[m - 1], SR, SL) if m >= 2 else -1
        next_k = mv[j] if j < n - 1 else -1
        dr = rows[j] - rows[i]
        dc = cols[j] - cols[i]
        nd = min(abs(dr), abs(dc))
        ns = max(abs(dr), abs(dc)) - nd
        piece = (po[j] - po[i]) + (pd[j] - pd[i]) * SQRT2
        shorter = piece > (ns + nd * SQRT2) + COST_TOL
        inner = pb[j - 1] - pb[i] if j >= i + 2 else 0
        old_b = inner + (1 if (prev_k >= 0 and prev_k != mv[i]) else 0) \
            + (1 if (next_k >= 0 and next_k != mv[j - 1]) else 0)
        kd, ks = _shape_moves(dr, dc)
        best_b = old_b if not shorter else 1 << 30
        best_df = -1
        for o in range(2):
            df = o == 0
            if kd < 0 or ks < 0:
                if o == 1:
                    break
                f1 = kd if kd >= 0 else ks
                f2 = f1
                nb = 0
            else:
                f1 = kd if df else ks
                f2 = ks if df else kd
                nb = 1
            nb += (1 if (prev_k >= 0 and prev_k != f1) else 0) + (1 if (next_k >= 0 and next_k != f2) else 0)
            if nb < best_b and _shape_free(blocked, forbidden, has_forb, corner_cutting, a, dr, dc, df,
                                           SR, SL, L):
                best_b = nb
                best_df = o
        if best_df >= 0:
            m0 = m
            m = _emit_shape(out, m, a, dr, dc, best_df == 0, SR)
            fresh[m0:m] = 1
            changed += 1
            i = j
            continue
        # no gain: keep the path up to its first bend after i (or to j)
        t = i + 1
        while t < j and mv[t] == mv[i]:
            t += 1
        for u in range(i + 1, t + 1):
            out[m] = flat[u]
            m += 1
        i = t
    return out[:m], changed, fresh[:m]


@njit(**NUMBA_OPTS)
def remove_loops(flat, gen, mark, rec):
    """Cut out every loop (a node visited twice) of a legal flat path; stamps `mark` with
    gen and keeps each node's position in rec[:, F_NEXT]. Returns the new path."""
    n = flat.shape[0]
    out = np.empty(n, dtype=np.int64)
    t_seen = np.int32(gen << MARK_SHIFT)
    m = 0
    for i in range(n):
        node = flat[i]
        if (mark[node] >> MARK_SHIFT) == gen:
            pos = rec[node, K.F_NEXT]
            if pos < m and out[pos] == node:
                # drop the loop out[pos + 1 : m] (their stamps stay; positions checked above)
                m = pos + 1
                continue
        mark[node] = t_seen
        rec[node, K.F_NEXT] = m
        out[m] = node
        m += 1
    return out[:m]


# --- the whole clean-up in one call ------------------------------------------------------

@njit(**NUMBA_OPTS)
def _octile(a, b, SR, SL):
    ta = a - (a // SL) * SL
    tb = b - (b // SL) * SL
    ra = ta // SR
    rb = tb // SR
    dr = abs(ra - rb)
    dc = abs((ta - ra * SR) - (tb - rb * SR))
    lo = min(dr, dc)
    return (max(dr, dc) - lo) + lo * SQRT2


@njit(**NUMBA_OPTS)
def _next_active(flat, fresh, SR, SL):
    """The nodes whose scan the next straightening pass repeats: from BACK_BENDS bends
    before each run of fresh (just replaced) nodes to its end. Elsewhere the path ahead of
    a node is what the last pass saw, so its scan would find nothing new."""
    n = flat.shape[0]
    act = np.zeros(n, dtype=np.uint8)
    i = n - 1
    while i >= 0:
        if not fresh[i]:
            i -= 1
            continue
        e = i
        while i > 0 and fresh[i - 1]:
            i -= 1
        b = i
        bends = 0
        while b > 0 and bends < BACK_BENDS:
            b -= 1
            if b >= 1 and _move_of(flat[b - 1], flat[b], SR, SL) != _move_of(flat[b], flat[b + 1], SR, SL):
                bends += 1
        act[b:e + 1] = 1
        i = b - 1
    return act


@njit(**NUMBA_OPTS)
def _straighten_loops(blocked, forbidden, shape, corner_cutting, via_cost, flat, cost, window, passes, gen,
                      mark, rec):
    """Up to `passes` straighten passes, each followed by remove_loops, while they shorten
    the path; after the first, a pass only rescans round the last pass's replacements
    (`_next_active`). Returns (flat, cost, replacements)."""
    SR = shape[2]
    SL = shape[1] * SR
    total = 0
    active = np.zeros(0, dtype=np.uint8)
    for _ in range(passes):
        new, changed, fresh = straighten(blocked, forbidden, shape, corner_cutting, flat, window, active)
        if changed == 0:
            break
        m = new.shape[0]
        new = remove_loops(new, gen, mark, rec)
        o, d, v = flat_metrics(new, SR, SL)
        c = o + d * SQRT2 + v * via_cost
        if c > cost + COST_TOL:  # cannot happen: no replacement is longer
            break
        gain = c < cost - COST_TOL
        flat = new
        cost = c
        total += changed
        if not gain:
            break  # only bends went: another pass would find little
        # a loop cut moves the indices: then rescan everything
        active = _next_active(flat, fresh, SR, SL) if new.shape[0] == m else np.zeros(0, dtype=np.uint8)
    return flat, cost, total


@njit(**NUMBA_OPTS)
def cleanup_flat(blocked, forbidden, shape, corner_cutting, via_cost, flat, passes, window, radius,
                 gen, mark, rec, prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit):
    """The clean-up of a legal flat path (see the module docstring), using the generation
    stamps gen (tube), gen + 1 (tube search), gen + 2 (loop removal) of `mark`. Returns
    (flat path, whether the tube search gained, straightening replacements)."""
    SR = shape[2]
    SL = shape[1] * SR
    if flat.shape[0] <= 2:
        return flat, False, 0
    if window <= 0:
        window = flat.shape[0]
    o, d, v = flat_metrics(flat, SR, SL)
    cost = o + d * SQRT2 + v * via_cost
    flat, cost, changed = _straighten_loops(blocked, forbidden, shape, corner_cutting, via_cost, flat, cost,
                                            window, passes, gen + 2, mark, rec)
    gained = False
    # one layer and as long as the octile distance of its ends: already a shortest path
    tight = v == 0 and cost <= _octile(flat[0], flat[flat.shape[0] - 1], SR, SL) + COST_TOL
    if radius > 0 and not tight:
        found, _exp = tube_search(blocked, forbidden, shape, corner_cutting, via_cost, flat, radius, gen,
                                  mark, rec, prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit)
        if found:  # it always is for a legal input (which lies in the tube)
            new = path_flat(mark, flat[flat.shape[0] - 1], SR, SL)
            o2, d2, v2 = flat_metrics(new, SR, SL)
            c2 = o2 + d2 * SQRT2 + v2 * via_cost
            if c2 < cost - COST_TOL:
                gained = True
                flat, cost, c = _straighten_loops(blocked, forbidden, shape, corner_cutting, via_cost, new, c2,
                                                  window, passes, gen + 2, mark, rec)
                changed += c
    return flat, gained, changed


@njit(**NUMBA_OPTS)
def _input_flat(cells, goal, blocked, forbidden, shape, corner_cutting, mark):
    """(flat path, code): the path of `cells` checked (code -1 = legal, -2 = a cell outside
    the grid or blocked, i >= 0 = the step out of cell i is illegal), or if goal >= 0 the
    searcher's last path, read from `mark` back from goal."""
    if goal >= 0:
        return path_flat(mark, goal, shape[2], shape[1] * shape[2]), -1
    flat, ok = K.flat_cells(cells, shape, blocked)
    if not ok:
        return flat, -2
    return flat, check_flat_path(blocked, forbidden, shape, corner_cutting, flat)


@njit(**NUMBA_OPTS)
def cleanup_kernel(cells, goal, ndim, blocked, forbidden, shape, corner_cutting, via_cost, passes, window,
                   radius, gen, mark, rec, prv, head, tail, tkey, gmask, inc_p, inc_q, low_bit):
    """The whole clean-up in one call, on `cells` ((n, ndim) unpadded) or the searcher's last
    path (goal >= 0), see `_input_flat`. Returns (code, cells, orth, diag, vias); cells is
    empty unless code == -1."""
    flat, code = _input_flat(cells, goal, blocked, forbidden, shape, corner_cutting, mark)
    if code != -1:
        return code, np.empty((0, ndim), dtype=np.int64), 0, 0, 0
    flat, _gained, _changed = cleanup_flat(blocked, forbidden, shape, corner_cutting, via_cost, flat, passes,
                                           window, radius, gen, mark, rec, prv, head, tail, tkey, gmask,
                                           inc_p, inc_q, low_bit)
    o, d, v = flat_metrics(flat, shape[2], shape[1] * shape[2])
    return -1, unflatten(flat, shape, ndim), o, d, v


@njit(**NUMBA_OPTS)
def straighten_kernel(cells, goal, ndim, blocked, forbidden, shape, corner_cutting, via_cost, passes, window,
                      gen, mark, rec):
    """`cleanup_kernel` without the corridor search (radius 0), with fewer arguments: the
    call's own overhead counts on short paths."""
    flat, code = _input_flat(cells, goal, blocked, forbidden, shape, corner_cutting, mark)
    if code != -1:
        return code, np.empty((0, ndim), dtype=np.int64), 0, 0, 0
    SR = shape[2]
    SL = shape[1] * SR
    if flat.shape[0] > 2:
        o, d, v = flat_metrics(flat, SR, SL)
        flat, _cost, _changed = _straighten_loops(blocked, forbidden, shape, corner_cutting, via_cost, flat,
                                                  o + d * SQRT2 + v * via_cost,
                                                  window if window > 0 else flat.shape[0], passes, gen + 2,
                                                  mark, rec)
    o, d, v = flat_metrics(flat, SR, SL)
    return -1, unflatten(flat, shape, ndim), o, d, v


@njit(**NUMBA_OPTS)
def unflatten(flat, shape, ndim):
    """Unpadded (n, ndim) cells of padded flat indices."""
    SR = shape[2]
    SL = shape[1] * SR
    inv_sl = 1.0 / SL
    inv_sr = 1.0 / SR
    n = flat.shape[0]
    out = np.empty((n, ndim), dtype=np.int64)
    for i in range(n):
        layer = K._div(flat[i], inv_sl)
        t = flat[i] - layer * SL
        r = K._div(t, inv_sr)
        if ndim == 3:
            out[i, 0] = layer
        out[i, ndim - 2] = r - 1
        out[i, ndim - 1] = t - r * SR - 1
    return out


# --- the wrapper ----------------------------------------------------------------------------

_NO_CELLS = np.zeros((0, 3), dtype=np.int64)  # the cells argument when the path is read from mark


def check_options(passes, window, radius) -> None:
    """SearchError unless every clean-up option is an int >= 0."""
    for name, v in (("passes", passes), ("window", window), ("radius", radius)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 0:
            raise SearchError(f"cleanup {name} must be an int >= 0, got {v!r}")


def run_cleanup(searcher: "Searcher", cells: np.ndarray | None, goal: int, passes: int = DEFAULT_PASSES,
                window: int = DEFAULT_WINDOW, radius: int = DEFAULT_RADIUS):
    """`cleanup_kernel` on the searcher's arrays (options already checked): (code, cells,
    orth, diag, vias). goal >= 0: clean the path of the searcher's last query, which ended
    at padded flat node goal (what Searcher.find(cleanup=True) does)."""
    if cells is None:
        cells = _NO_CELLS
    if searcher._gen + GENS >= K.GEN_LIMIT:
        if goal >= 0:  # the stamps are about to be cleared: take the path out first
            cells = K.path_cells(searcher._mark, goal, searcher.padded_shape, searcher.ndim)[0]
            goal = -1
        searcher._mark[:] = 0
        searcher._gen = 0
    gen = searcher._gen + 1
    searcher._gen += GENS
    forb = searcher._no_forbidden if searcher._forbidden is None else searcher._flat_forbidden
    if radius == 0:
        return straighten_kernel(cells, goal, searcher.ndim, searcher._flat_blocked, forb, searcher.padded_shape,
                                 searcher.corner_cutting, searcher._via_cost, passes, window, gen,
                                 searcher._mark, searcher._rec)
    head, tail, tkey, gmask, prv, _kernel = searcher._query_state(K.ALG_ASTAR)
    return cleanup_kernel(cells, goal, searcher.ndim, searcher._flat_blocked, forb, searcher.padded_shape,
                          searcher.corner_cutting, searcher.via_cost, passes, window, radius, gen,
                          searcher._mark, searcher._rec, prv, head, tail, tkey, gmask,
                          K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)


def cleanup_cells(cells: np.ndarray, searcher: "Searcher", *, passes: int = DEFAULT_PASSES,
                  window: int = DEFAULT_WINDOW, radius: int = DEFAULT_RADIUS) -> np.ndarray:
    """A path with the same end nodes as `cells`, legal on `searcher`'s current grid, never
    costlier (length + vias * via_cost), usually shorter, with vias where `cells` has them
    (unless radius > 0).

    `passes`: straightening passes (one-bend octile shortcuts, repeated while they shorten;
    0 = none); `window`: the longest shortcut in path steps (0 = no limit); `radius`: if
    > 0, an exact A* inside the corridor of that Chebyshev radius round the path follows.
    `cells` is (n, 3) layer/row/col or, for a 2-D searcher, (n, 2) row/col, as in
    `Path.cells`; it must be a legal path on the searcher's grid (else SearchError). The
    result has the same layout (int64). Only the searcher's scratch state is used; its grid
    is left as it was."""
    arr = cells if type(cells) is np.ndarray else np.asarray(cells)
    nd = searcher.ndim
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] != nd or arr.dtype.kind not in "iu":
        raise SearchError(f"cells must be a non-empty (n, {nd}) integer array for this {nd}-D searcher, "
                          f"got shape {arr.shape} dtype {arr.dtype}")
    if not (type(passes) is int and type(window) is int and type(radius) is int
            and passes >= 0 and window >= 0 and radius >= 0):  # the common case, checked fast
        check_options(passes, window, radius)
        passes, window, radius = int(passes), int(window), int(radius)
    if arr.dtype != np.int64 or not arr.flags.c_contiguous:
        arr = np.ascontiguousarray(arr, dtype=np.int64)
    code, out, _o, _d, _v = run_cleanup(searcher, arr, -1, passes, window, radius)
    if code == -2:
        bad = next(i for i in range(len(arr)) if not _free(searcher, arr[i]))
        raise SearchError(f"cells[{bad}] {tuple(int(v) for v in arr[bad])} is outside the grid or blocked")
    if code >= 0:
        raise SearchError(f"cells is not a legal path on this grid: the step from cells[{code}] "
                          f"{tuple(int(v) for v in arr[code])} to cells[{code + 1}] "
                          f"{tuple(int(v) for v in arr[code + 1])} is not a legal move")
    return out


def _free(searcher: "Searcher", cell) -> bool:
    c = [0] * (3 - searcher.ndim) + [int(v) for v in cell]
    if not all(0 <= x < n for x, n in zip(c, searcher.shape)):
        return False
    return not searcher.blocked[c[0], c[1], c[2]]


def warmup() -> None:
    """Compile (or load from cache) the clean-up kernel on a tiny grid (both entries)."""
    from .search import Searcher

    g = np.zeros((2, 4, 6), dtype=np.bool_)
    g[0, 1, 1:5] = True
    s = Searcher(g)
    s.find((0, 0, 0), (0, 2, 5), cleanup=True)
    cells = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 0, 3], [0, 0, 4], [0, 0, 5], [0, 1, 5], [0, 2, 5]])
    cleanup_cells(cells, s)
    cleanup_cells(cells, s, radius=1)
