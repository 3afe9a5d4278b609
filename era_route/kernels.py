"""Numba kernels: ERA*, relaxed A* (RA*) and exact A* on a padded 3-D grid. Not user API.

Arrays in, status codes and arrays out; this module imports only numpy and numba.
`era_route.search` owns the arrays, validates arguments and turns codes into errors.

Grid. The caller pads every layer of the (layers, rows, cols) grid with a ring of blocked
cells, so a node is a flat index into (layers, rows + 2, cols + 2) and a planar neighbour is
node + delta with no bounds check. Moves 0..7 are planar (numbering of `era_route.grid`),
8 is up a layer and 9 down (checked against the layer count). `blocked` is uint8 (1 = blocked); `forbidden` is uint16 with bit k forbidding
the move k out of a node (a length-1 array when there is none).

Costs, held exactly. A cost is p + q*sqrt(2) + v*via_cost for int32 counters p, q, v
(orthogonal units, diagonal units, vias). The float key that orders the queue is computed
afresh from the counters each time, never accumulated, so there is no drift: for
|p|, |q| < 2**22, distinct p + q*sqrt(2) differ by more than 1e-7 while the float error is
below 1e-9, so comparing keys is comparing exact values (exactly so for integer via costs).

Queue. Keys never decrease while a query runs and a push exceeds the last pop by at most
`window` (2*sqrt(2) for ERA*/RA*, 4*sqrt(2) for A*, or the via cost), so the open list is a
circular array of buckets of width 1/K, each a doubly linked list of nodes kept in key
order (ties in insertion order: FIFO). Pops are O(1) amortised; a push appends at a
bucket's tail unless keys in one bucket differ (rare), then walks back from the tail.
Starts are handed over sorted by key and fed in lazily, so their keys may spread over
any range.

Per-query cost. A node belongs to the current query only if its stamp equals the query's
generation number, so nothing proportional to the grid is cleared between queries.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .tables import CASE_OF_CODE, INC_P, INC_Q

NUMBA_OPTS = dict(cache=True, nogil=True)  # no fastmath: path choice needs exact comparisons

FOUND = 0
NOT_FOUND = 1
LIMIT = 2  # max_expansions reached

ALG_ERA = 0
ALG_RA = 1
ALG_ASTAR = 2

SQRT2 = np.sqrt(2.0)
BUCKET_SCALE = 64.0  # K: buckets per unit of cost

# planar moves (dr, dc) in era_route.grid's numbering
DR = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
DC = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)


def n_buckets(window: float) -> int:
    """Bucket count (a power of two) that holds every key within `window` of the minimum."""
    need = int(window * BUCKET_SCALE) + 4
    nb = 64
    while nb < need:
        nb *= 2
    return nb


@njit(**NUMBA_OPTS)
def _key(p, q, v, via_cost):
    return (p + v * via_cost) + q * SQRT2


@njit(**NUMBA_OPTS)
def _push(node, key, kf, head, tail, nxt, prv, mask):
    kf[node] = key
    s = np.int64(np.floor(key * BUCKET_SCALE)) & mask
    t = tail[s]
    if t == -1:
        head[s] = node
        tail[s] = node
        nxt[node] = -1
        prv[node] = -1
        return
    if kf[t] <= key:
        nxt[t] = node
        prv[node] = t
        nxt[node] = -1
        tail[s] = node
        return
    # keys in this bucket differ: walk back to the last node with key <= ours
    m = prv[t]
    while m != -1 and kf[m] > key:
        m = prv[m]
    if m == -1:
        h = head[s]
        nxt[node] = h
        prv[node] = -1
        prv[h] = node
        head[s] = node
    else:
        after = nxt[m]
        nxt[m] = node
        prv[node] = m
        nxt[node] = after
        prv[after] = node


@njit(**NUMBA_OPTS)
def _unlink(node, kf, head, tail, nxt, prv, mask):
    s = np.int64(np.floor(kf[node] * BUCKET_SCALE)) & mask
    a = prv[node]
    b = nxt[node]
    if a == -1:
        head[s] = b
    else:
        nxt[a] = b
    if b == -1:
        tail[s] = a
    else:
        prv[b] = a


@njit(**NUMBA_OPTS)
def search(alg, blocked, forbidden, shape, corner_cutting, via_cost,
           starts, start_key, start_p, start_q, goal, max_expansions,
           stamp, closed, gen, pred, cp, cq, cv, kf, nxt, prv, head, tail):
    """One query. Returns (status, expanded, pushed).

    shape: padded (L, R, C). starts: flat indices sorted by start_key = h(start), the key
    they enter the queue with; start_p/q: their initial counters (ERA*: D = h(start), so that
    with several starts D orders the queue like f = g + h; RA*/A*: g = 0).
    cp/cq/cv: ERA* D, or RA*/A* g. pred[n]: the move that reached n, -1 at a start.
    """
    L = shape[0]
    R = shape[1]
    C = shape[2]
    SR = C
    SL = R * C
    mask = head.shape[0] - 1
    has_forb = forbidden.shape[0] > 1
    astar = alg == ALG_ASTAR
    era = alg == ALG_ERA

    delta = np.empty(10, dtype=np.int64)
    for k in range(8):
        delta[k] = DR[k] * SR + DC[k]
    delta[8] = SL
    delta[9] = -SL
    goal_t = goal % SL
    gr = goal_t // SR
    gc = goal_t - gr * SR

    head[:] = -1
    tail[:] = -1

    n_starts = starts.shape[0]
    for i in range(n_starts):
        s = starts[i]
        stamp[s] = gen
        pred[s] = -1
        cp[s] = start_p[i]
        cq[s] = start_q[i]
        cv[s] = 0
        if s == goal and not astar:
            return FOUND, 0, 0
    next_start = 0
    qsize = 0
    cur = np.int64(np.floor(start_key[0] * BUCKET_SCALE))
    expanded = 0
    pushed = 0

    while True:
        # feed the starts that are due, then find the lowest non-empty bucket
        while True:
            while next_start < n_starts and np.int64(np.floor(start_key[next_start] * BUCKET_SCALE)) <= cur:
                _push(starts[next_start], start_key[next_start], kf, head, tail, nxt, prv, mask)
                qsize += 1
                next_start += 1
            if head[cur & mask] != -1:
                break
            if qsize == 0:
                if next_start >= n_starts:
                    return NOT_FOUND, expanded, pushed
                cur = np.int64(np.floor(start_key[next_start] * BUCKET_SCALE))
            else:
                cur += 1
        node = head[cur & mask]
        b = nxt[node]
        head[cur & mask] = b
        if b == -1:
            tail[cur & mask] = -1
        else:
            prv[b] = -1
        qsize -= 1

        if astar:
            closed[node] = gen
            if node == goal:
                return FOUND, expanded, pushed
        expanded += 1
        if max_expansions > 0 and expanded > max_expansions:
            return LIMIT, expanded, pushed

        t = node % SL
        r = t // SR
        c = t - r * SR
        dx = gc - c
        dy = gr - r
        np_ = cp[node]
        nq = cq[node]
        nv = cv[node]
        case = 0
        if era:
            a = abs(dx)
            bb = abs(dy)
            sx = np.int64(dx > 0) - np.int64(dx < 0)
            sy = np.int64(dy > 0) - np.int64(dy < 0)
            sab = np.int64(a > bb) - np.int64(a < bb)
            code = ((sx + 1) * 3 + (sy + 1)) * 3 + (sab + 1)
            code = ((code * 2 + np.int64(a == 1)) * 2 + np.int64(bb == 1)) * 2 + np.int64(abs(a - bb) == 1)
            case = CASE_OF_CODE[code]
        forb = np.uint16(0)
        if has_forb:
            forb = forbidden[node]
        layer = 0
        kmax = 8
        if L > 1:
            layer = node // SL
            kmax = 10
        for k in range(kmax):
            if k == 8 and layer == L - 1:
                continue
            if k == 9 and layer == 0:
                continue
            n = node + delta[k]
            if blocked[n]:
                continue
            if has_forb and (forb >> k) & 1:
                continue
            if k < 8 and (k & 1) and not corner_cutting:
                if blocked[node + delta[k - 1]] or blocked[node + delta[(k + 1) & 7]]:
                    continue
            seen = stamp[n] == gen
            if seen and not astar:
                continue
            if astar and seen and closed[n] == gen:
                continue
            # cost counters of n
            if era:
                if k < 8:
                    p2 = np_ + INC_P[case, k]
                    q2 = nq + INC_Q[case, k]
                    v2 = nv
                else:
                    p2 = np_
                    q2 = nq
                    v2 = nv + 1
                key = _key(p2, q2, v2, via_cost)
            else:
                p2 = np_
                q2 = nq
                v2 = nv
                if k >= 8:
                    v2 += 1
                elif k & 1:
                    q2 += 1
                else:
                    p2 += 1
                if astar and seen:
                    if _key(p2, q2, v2, via_cost) >= _key(cp[n], cq[n], cv[n], via_cost):
                        continue
                    _unlink(n, kf, head, tail, nxt, prv, mask)
                    qsize -= 1
                if k < 8:
                    rr = r + DR[k]
                    cc = c + DC[k]
                else:
                    rr = r
                    cc = c
                a = abs(gc - cc)
                bb = abs(gr - rr)
                lo = min(a, bb)
                key = _key(p2 + (max(a, bb) - lo), q2 + lo, v2, via_cost)
            stamp[n] = gen
            pred[n] = k
            cp[n] = p2
            cq[n] = q2
            cv[n] = v2
            if n == goal and not astar:
                return FOUND, expanded, pushed + 1
            _push(n, key, kf, head, tail, nxt, prv, mask)
            qsize += 1
            pushed += 1


@njit(**NUMBA_OPTS)
def path_length_nodes(pred, goal, shape):
    """Number of nodes on the path that ends at goal (walking predecessors)."""
    SR = shape[2]
    SL = shape[1] * shape[2]
    n = goal
    count = 1
    while pred[n] != -1:
        k = pred[n]
        if k < 8:
            n -= DR[k] * SR + DC[k]
        elif k == 8:
            n -= SL
        else:
            n += SL
        count += 1
    return count


@njit(**NUMBA_OPTS)
def reconstruct(pred, goal, shape, out):
    """Fill out (n, 3) with unpadded (layer, row, col) from start to goal."""
    SR = shape[2]
    SL = shape[1] * shape[2]
    n = goal
    i = out.shape[0] - 1
    while True:
        layer = n // SL
        t = n - layer * SL
        r = t // SR
        out[i, 0] = layer
        out[i, 1] = r - 1
        out[i, 2] = t - r * SR - 1
        k = pred[n]
        if k == -1:
            break
        if k < 8:
            n -= DR[k] * SR + DC[k]
        elif k == 8:
            n -= SL
        else:
            n += SL
        i -= 1
