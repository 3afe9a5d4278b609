"""Numba flood fills of a window's free space (not user API): which nodes of a window a wire
can leave it from, for `Router._escaping`; the pocket of free space around a pin, for
rip-up's `could_free`; and the connected components of the whole grid's free space, with
the test whether a search can join two of them, for `era_route.components`.

Imports numpy, numba and the move table of `era_route.grid`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import grid

NUMBA_OPTS = dict(cache=True, nogil=True)
INLINE = dict(cache=True, nogil=True, inline="always")  # small helpers of the scans
_DR = np.ascontiguousarray(grid.DIRS[:, 0])
_DC = np.ascontiguousarray(grid.DIRS[:, 1])
# the via move bits as literals of this module (as in halo.py): numba freezes globals into
# its on-disk cache, which is refreshed when this file changes, not when grid.py does
UP, DOWN = 8, 9
assert (UP, DOWN) == (grid.UP, grid.DOWN)


@njit(**NUMBA_OPTS)
def escaping(free: np.ndarray, forb: np.ndarray) -> np.ndarray:
    """(layers, h, w) bool: the free nodes of the window from which a chain of allowed moves
    over free nodes reaches a free node on the window's rim (its first or last row or
    column). A node n is reached when its move k is allowed (bit k of forb[n] clear) and
    leads to a reached node; vias count as moves. Breadth first from the rim, backwards
    along the moves: work proportional to the window."""
    L, h, w = free.shape
    reach = np.zeros((L, h, w), dtype=np.bool_)
    queue = np.empty(L * h * w, dtype=np.int64)
    tail = 0
    for lay in range(L):
        for r in range(h):
            for c in range(w):
                if (r == 0 or r == h - 1 or c == 0 or c == w - 1) and free[lay, r, c]:
                    reach[lay, r, c] = True
                    queue[tail] = (lay * h + r) * w + c
                    tail += 1
    head = 0
    while head < tail:
        m = queue[head]
        head += 1
        lay, rc = m // (h * w), m % (h * w)
        r, c = rc // w, rc % w
        for k in range(8):  # n = m - d_k reaches m by move k
            nr, nc = r - _DR[k], c - _DC[k]
            if 0 <= nr < h and 0 <= nc < w and free[lay, nr, nc] and not reach[lay, nr, nc] \
                    and not (forb[lay, nr, nc] >> k) & 1:
                reach[lay, nr, nc] = True
                queue[tail] = (lay * h + nr) * w + nc
                tail += 1
        if lay > 0 and free[lay - 1, r, c] and not reach[lay - 1, r, c] and not (forb[lay - 1, r, c] >> UP) & 1:
            reach[lay - 1, r, c] = True
            queue[tail] = ((lay - 1) * h + r) * w + c
            tail += 1
        if lay < L - 1 and free[lay + 1, r, c] and not reach[lay + 1, r, c] \
                and not (forb[lay + 1, r, c] >> DOWN) & 1:
            reach[lay + 1, r, c] = True
            queue[tail] = ((lay + 1) * h + r) * w + c
            tail += 1
    return reach


@njit(**NUMBA_OPTS)
def pocket(free: np.ndarray, forb: np.ndarray, seeds: np.ndarray, rim: np.ndarray) -> tuple[np.ndarray, bool]:
    """(seen, open): the nodes of a window joined to the `seeds` (flat indices into the
    window, (layer * h + row) * w + col) by chains of free nodes, a step counting where its
    move is allowed either way (bit k clear at one end or the opposite bit at the other; vias
    as moves), and whether such a chain reaches the window's rim. `rim` = (first row, last
    row, first col, last col) that count as the rim (-1 or h / w for a side on the grid's
    edge, beyond which there is nothing). Stops at the first rim node: work proportional to
    the pocket, at most the window."""
    L, h, w = free.shape
    seen = np.zeros((L, h, w), dtype=np.bool_)
    queue = np.empty(L * h * w, dtype=np.int64)
    tail = 0
    for s in seeds:
        lay, rc = s // (h * w), s % (h * w)
        if not seen[lay, rc // w, rc % w]:
            seen[lay, rc // w, rc % w] = True
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        m = queue[head]
        head += 1
        lay, rc = m // (h * w), m % (h * w)
        r, c = rc // w, rc % w
        if r == rim[0] or r == rim[1] or c == rim[2] or c == rim[3]:
            return seen, True
        for k in range(8):
            nr, nc = r + _DR[k], c + _DC[k]
            if 0 <= nr < h and 0 <= nc < w and free[lay, nr, nc] and not seen[lay, nr, nc] \
                    and (not (forb[lay, r, c] >> k) & 1 or not (forb[lay, nr, nc] >> ((k + 4) % 8)) & 1):
                seen[lay, nr, nc] = True
                queue[tail] = (lay * h + nr) * w + nc
                tail += 1
        if lay > 0 and free[lay - 1, r, c] and not seen[lay - 1, r, c] \
                and (not (forb[lay, r, c] >> DOWN) & 1 or not (forb[lay - 1, r, c] >> UP) & 1):
            seen[lay - 1, r, c] = True
            queue[tail] = ((lay - 1) * h + r) * w + c
            tail += 1
        if lay < L - 1 and free[lay + 1, r, c] and not seen[lay + 1, r, c] \
                and (not (forb[lay, r, c] >> UP) & 1 or not (forb[lay + 1, r, c] >> DOWN) & 1):
            seen[lay + 1, r, c] = True
            queue[tail] = ((lay + 1) * h + r) * w + c
            tail += 1
    return seen, False


@njit(**INLINE)
def _root(parent: np.ndarray, n: int) -> int:
    while parent[n] != n:
        parent[n] = parent[parent[n]]  # path halving
        n = parent[n]
    return n


@njit(**NUMBA_OPTS)
def _union(parent: np.ndarray, a: int, b: int) -> None:
    """Join the sets of a and b under the lesser root (so a root is its set's least member)."""
    a, b = _root(parent, a), _root(parent, b)
    if a < b:
        parent[b] = a
    elif b < a:
        parent[a] = b


@njit(**NUMBA_OPTS)
def _step_ok(hard, forb, corner_cutting, lay, r, c, k, nl, nr, nc) -> bool:
    """Whether the step by move k from node (lay, r, c) to (nl, nr, nc), both free for
    every net, joins them (`label_free`)."""
    back = (k + 4) % 8 if k < 8 else 17 - k  # the opposite move
    if (forb[lay, r, c] >> k) & 1 and (forb[nl, nr, nc] >> back) & 1:
        return False
    return not (k < 8 and k & 1 and not corner_cutting and (hard[lay, nr, c] or hard[lay, r, nc]))


@njit(**NUMBA_OPTS)
def _near(L, R, C, lay, r, c, k):
    """(inside, layer, row, col) of the node one move k from (lay, r, c)."""
    if k < 8:
        nl, nr, nc = lay, r + _DR[k], c + _DC[k]
    else:
        nl, nr, nc = lay + (1 if k == UP else -1), r, c
    return 0 <= nl < L and 0 <= nr < R and 0 <= nc < C, nl, nr, nc


@njit(**INLINE)
def _link(parent: np.ndarray, root: int, m: int) -> int:
    """Join node m's set to the set whose root is `root` (the lesser root stays): the root."""
    if parent[m] == root:  # most often, on open ground
        return root
    rm = _root(parent, m)
    if rm < root:
        parent[root] = rm
        return rm
    if root < rm:
        parent[rm] = root
    return root


@njit(**INLINE)
def _joins(ff: np.ndarray, n: int, k: int, m: int, back: int) -> bool:
    """Whether move k from n to m is allowed either way (bit k clear at n, or `back` at m)."""
    return not (ff[n] >> k) & 1 or not (ff[m] >> back) & 1


@njit(**NUMBA_OPTS)
def label_free(hard: np.ndarray, owner: np.ndarray, forb: np.ndarray, corner_cutting: bool) -> tuple[np.ndarray, int]:
    """(labels, count): a label (1..count, int32, (layers, rows, cols)) per node that is
    free for every net (not `hard` blocked, `owner` 0: no net's pin reservation), shared
    exactly by the free nodes it is joined to by chains of steps; 0 for the other nodes. A
    step joins two free nodes where its move is allowed either way (bit k of `forb` clear
    at one end or the opposite bit at the other; vias as moves) and, for a diagonal
    without `corner_cutting`, both orthogonal nodes it passes are not `hard` blocked. So
    every step a search may take between two such nodes, on this grid or on one with more
    nodes blocked or more moves forbidden, joins nodes of one label. One scan, union-find
    over the steps back to the nodes already scanned (written out: (0,-1), (-1,-1),
    (-1,0), (-1,1) and down, moves 4-7 and 9 of `era_route.grid`): work proportional to
    the grid."""
    L, R, C = hard.shape
    N, RC = L * R * C, R * C
    hf, of, ff = hard.reshape(-1), owner.reshape(-1), forb.reshape(-1)
    free = np.empty(N, dtype=np.bool_)
    for n in range(N):
        free[n] = not hf[n] and of[n] == 0
    parent = np.empty(N, dtype=np.int32)
    for lay in range(L):
        for r in range(R):
            row = lay * RC + r * C
            for c in range(C):
                n = row + c
                parent[n] = n
                if not free[n]:
                    continue
                root = n
                if c > 0 and free[n - 1] and _joins(ff, n, 4, n - 1, 0):
                    root = _link(parent, root, n - 1)
                if r > 0:
                    up = n - C
                    if c > 0 and free[up - 1] and _joins(ff, n, 5, up - 1, 1) and \
                            (corner_cutting or not (hf[up] or hf[n - 1])):
                        root = _link(parent, root, up - 1)
                    if free[up] and _joins(ff, n, 6, up, 2):
                        root = _link(parent, root, up)
                    if c < C - 1 and free[up + 1] and _joins(ff, n, 7, up + 1, 3) and \
                            (corner_cutting or not (hf[up] or hf[n + 1])):
                        root = _link(parent, root, up + 1)
                if lay > 0 and free[n - RC] and _joins(ff, n, DOWN, n - RC, UP):
                    root = _link(parent, root, n - RC)
    # a root is its set's least node and every parent lies before its node, so in scan
    # order a node's parent already holds its label (a node not free is in no set)
    count = 0
    for n in range(N):
        p = parent[n]
        if not free[n]:
            parent[n] = 0
        elif p == n:
            count += 1
            parent[n] = count
        else:
            parent[n] = parent[p]
    return parent.reshape((L, R, C)), count


@njit(**NUMBA_OPTS)
def _join_step(labels, alias, hard, owner, forb, corner_cutting, L, R, C, lay, r, c, k) -> None:
    """Join the label sets of node (lay, r, c) and its neighbour by move k where that step
    joins two nodes free for every net (`label_free`'s rule)."""
    ok, nl, nr, nc = _near(L, R, C, lay, r, c, k)
    if ok and not hard[lay, r, c] and owner[lay, r, c] == 0 and not hard[nl, nr, nc] and \
            owner[nl, nr, nc] == 0 and _step_ok(hard, forb, corner_cutting, lay, r, c, k, nl, nr, nc):
        _union(alias, labels[lay, r, c], labels[nl, nr, nc])


@njit(**NUMBA_OPTS)
def merge_box(labels: np.ndarray, alias: np.ndarray, count: int, hard: np.ndarray, owner: np.ndarray,
              forb: np.ndarray, corner_cutting: bool, r0: int, r1: int, c0: int, c1: int,
              hard_was: np.ndarray, forb_was: np.ndarray) -> int:
    """After nodes of rows [r0, r1) x cols [c0, c1) (every layer) were freed or moves
    there allowed (`hard_was` / `forb_was`: the box as it was), keep `labels` true: a node
    that changed and is free for every net takes a new label if it has none (count + 1,
    ...), and `alias` (a union-find over the labels, with room for the new ones) joins the
    sets of every step that may now join two free nodes: the steps of each changed node,
    and, where a node was freed, the diagonals that pass it. Returns the new count. Work
    proportional to the box."""
    L, R, C = hard.shape
    changed = np.empty(L * (r1 - r0) * (c1 - c0), dtype=np.int64)  # (lay * R + r) * C + c
    was_freed = np.empty(len(changed), dtype=np.bool_)
    m = 0
    for lay in range(L):
        for r in range(r0, r1):
            for c in range(c0, c1):
                freed = hard_was[lay, r - r0, c - c0] and not hard[lay, r, c]
                if not freed and forb_was[lay, r - r0, c - c0] == forb[lay, r, c]:
                    continue
                changed[m], was_freed[m] = (lay * R + r) * C + c, freed
                m += 1
                if not hard[lay, r, c] and owner[lay, r, c] == 0 and labels[lay, r, c] == 0:
                    count += 1
                    labels[lay, r, c] = count
                    alias[count] = count
    for j in range(m):
        lay, rc = changed[j] // (R * C), changed[j] % (R * C)
        r, c = rc // C, rc % C
        for k in range(10):
            _join_step(labels, alias, hard, owner, forb, corner_cutting, L, R, C, lay, r, c, k)
        if was_freed[j] and not corner_cutting:  # the diagonals between its orthogonal neighbours
            if c > 0:
                _join_step(labels, alias, hard, owner, forb, corner_cutting, L, R, C, lay, r, c - 1, 7)
                _join_step(labels, alias, hard, owner, forb, corner_cutting, L, R, C, lay, r, c - 1, 1)
            if c < C - 1:
                _join_step(labels, alias, hard, owner, forb, corner_cutting, L, R, C, lay, r, c + 1, 5)
                _join_step(labels, alias, hard, owner, forb, corner_cutting, L, R, C, lay, r, c + 1, 3)
    return count


@njit(**NUMBA_OPTS)
def _local(labels: np.ndarray, alias: np.ndarray, own: np.ndarray, keys: np.ndarray, n: int) -> int:
    """Node n's member of `joined`'s sets: its label set's (M + its rank in `keys`), or its
    rank in `own` (M = len(own)); -1 for a node that is neither."""
    lab = labels[n]
    if lab > 0:
        return len(own) + np.searchsorted(keys, _root(alias, lab))
    k = np.searchsorted(own, n)
    return k if k < len(own) and own[k] == n else -1


@njit(**NUMBA_OPTS)
def joined(labels: np.ndarray, alias: np.ndarray, own: np.ndarray, starts: np.ndarray, goal: int) -> bool:
    """Whether a search from the `starts` to `goal` (flat indices) may succeed on a grid
    labelled by `label_free` (and `merge_box`, whose sets of labels `alias` holds) where,
    besides the labelled nodes, only the nodes `own` (sorted flat indices: the routing
    net's own pin reservations) are free: a labelled set meets another through own nodes
    next to both (any of the ten steps). False proves there is no way; True when it may be
    (or a start or the goal is neither labelled nor own). Work proportional to the own
    nodes and the starts."""
    L, R, C = labels.shape
    flat = labels.reshape(-1)
    M = len(own)
    # the label sets that can meet: those next to an own node, the starts' and the goal's
    cand = np.empty(M * 10 + len(starts) + 1, dtype=np.int32)
    m = 0
    for a in range(M):
        lay, rc = own[a] // (R * C), own[a] % (R * C)
        for k in range(10):
            ok, nl, nr, nc = _near(L, R, C, lay, rc // C, rc % C, k)
            if ok and flat[(nl * R + nr) * C + nc] > 0:
                cand[m] = _root(alias, flat[(nl * R + nr) * C + nc])
                m += 1
    for s in starts:
        if flat[s] > 0:
            cand[m] = _root(alias, flat[s])
            m += 1
    if flat[goal] > 0:
        cand[m] = _root(alias, flat[goal])
        m += 1
    keys = np.unique(cand[:m])
    parent = np.arange(M + len(keys), dtype=np.int32)
    for a in range(M):
        lay, rc = own[a] // (R * C), own[a] % (R * C)
        for k in range(10):
            ok, nl, nr, nc = _near(L, R, C, lay, rc // C, rc % C, k)
            if ok:
                b = _local(flat, alias, own, keys, (nl * R + nr) * C + nc)
                if b >= 0:
                    _union(parent, a, b)
    g = _local(flat, alias, own, keys, goal)
    if g < 0:
        return True
    g = _root(parent, g)
    for s in starts:
        t = _local(flat, alias, own, keys, s)
        if t < 0 or _root(parent, t) == g:
            return True
    return False


def warmup() -> None:
    """Load (or compile) the kernels on a tiny window."""
    free = np.ones((2, 3, 3), dtype=np.bool_)
    forb = np.zeros((2, 3, 3), dtype=np.uint16)
    escaping(free, forb)
    pocket(free, forb, np.array([4], dtype=np.int64), np.array([0, 2, 0, 2], dtype=np.int64))
    for own_t in (np.int8, np.int16, np.int32):  # the router's owner types
        owner = np.zeros(free.shape, dtype=own_t)
        labels, count = label_free(~free, owner, forb, False)
        alias = np.arange(count + 1 + free.size, dtype=np.int32)
        merge_box(labels, alias, count, ~free, owner, forb, False, 0, 2, 0, 2,
                  np.ones((2, 2, 2), dtype=np.bool_), forb[:, :2, :2].copy())
    joined(labels, alias, np.array([4], dtype=np.int64), np.array([13], dtype=np.int64), 0)
