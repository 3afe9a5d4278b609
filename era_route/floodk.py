"""Numba flood fills of a window's free space (not user API): which nodes of a window a wire
can leave it from, for `Router._escaping`; and the pocket of free space around a pin, for
rip-up's `could_free`.

Imports numpy, numba and the move table of `era_route.grid`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import grid

NUMBA_OPTS = dict(cache=True, nogil=True)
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


def warmup() -> None:
    """Load (or compile) both kernels on a tiny window."""
    free = np.ones((2, 3, 3), dtype=np.bool_)
    forb = np.zeros((2, 3, 3), dtype=np.uint16)
    escaping(free, forb)
    pocket(free, forb, np.array([4], dtype=np.int64), np.array([0, 2, 0, 2], dtype=np.int64))
