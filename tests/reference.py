"""Slow, obviously-correct reference searches (plain Python, heapq, float costs).

Independent of era_route: the move rules are those of tests/validate.py (restated from
era_route/grid.py): 8 planar moves (1 orthogonal, sqrt(2) diagonal), vias 8 = up a layer,
9 = down, cost `via_cost`; a diagonal needs both orthogonal neighbours free unless
`corner_cutting`; bit k of forbidden[cell] forbids leaving the cell by move k.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

ROOT2 = math.sqrt(2.0)
PLANAR = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))  # k = 0..7


def _norm(blocked, forbidden):
    blocked = np.asarray(blocked, dtype=bool)
    grid = blocked if blocked.ndim == 3 else blocked[None]
    if forbidden is not None:
        forbidden = np.asarray(forbidden)
        forbidden = forbidden if forbidden.ndim == 3 else forbidden[None]
        assert forbidden.shape == grid.shape
    return blocked.ndim, grid, forbidden


def _cells(cells, ndim):
    arr = np.asarray(cells, dtype=np.int64)
    if arr.ndim == 1:
        arr = arr[None]
    out = []
    for c in arr:
        t = tuple(int(v) for v in c)
        out.append(t if ndim == 3 else (0,) + t)
    return out


def neighbours(grid, forbidden, node, corner_cutting, via_cost):
    """(neighbour, step cost) pairs out of node = (layer, row, col)."""
    L, R, C = grid.shape
    l, r, c = node
    mask = int(forbidden[l, r, c]) if forbidden is not None else 0
    for k, (dr, dc) in enumerate(PLANAR):
        if (mask >> k) & 1:
            continue
        r2, c2 = r + dr, c + dc
        if not (0 <= r2 < R and 0 <= c2 < C) or grid[l, r2, c2]:
            continue
        if dr and dc:
            if not corner_cutting and (grid[l, r + dr, c] or grid[l, r, c + dc]):
                continue
            yield (l, r2, c2), ROOT2
        else:
            yield (l, r2, c2), 1.0
    for k, dl in ((8, 1), (9, -1)):
        if (mask >> k) & 1:
            continue
        l2 = l + dl
        if 0 <= l2 < L and not grid[l2, r, c]:
            yield (l2, r, c), float(via_cost)


def _settled(blocked, starts, *, corner_cutting=False, forbidden=None, via_cost=1.0):
    """Yield (cell, optimal cost) in Dijkstra's settling order from the nearest start."""
    ndim, grid, forbidden = _norm(blocked, forbidden)
    dist = {}
    heap = []
    for s in _cells(starts, ndim):
        if s not in dist:
            dist[s] = 0.0
            heap.append((0.0, s))
    heapq.heapify(heap)
    done = set()
    while heap:
        d, node = heapq.heappop(heap)
        if node in done:
            continue
        done.add(node)
        yield node, d
        for nb, w in neighbours(grid, forbidden, node, corner_cutting, via_cost):
            nd = d + w
            if nb not in done and nd < dist.get(nb, math.inf):
                dist[nb] = nd
                heapq.heappush(heap, (nd, nb))


def dijkstra(blocked, starts, goal, *, corner_cutting=False, forbidden=None, via_cost=1.0):
    """Optimal cost from the nearest of `starts` (a cell or a sequence of cells) to `goal`,
    or None if unreachable. Cells are (row, col) for 2-D `blocked`, (layer, row, col) for 3-D."""
    goal3 = _cells(goal, np.asarray(blocked).ndim)[0]
    for node, d in _settled(blocked, starts, corner_cutting=corner_cutting, forbidden=forbidden,
                            via_cost=via_cost):
        if node == goal3:
            return d
    return None


def dijkstra_all(blocked, starts, *, corner_cutting=False, forbidden=None, via_cost=1.0):
    """Optimal cost to every reachable cell (dict keyed by (layer, row, col))."""
    return dict(_settled(blocked, starts, corner_cutting=corner_cutting, forbidden=forbidden,
                         via_cost=via_cost))


def reachable(blocked, starts, goal, *, corner_cutting=False, forbidden=None):
    """Plain BFS reachability (ignores costs)."""
    ndim, grid, forbidden = _norm(blocked, forbidden)
    goal3 = _cells(goal, ndim)[0]
    seen = set(_cells(starts, ndim))
    stack = list(seen)
    while stack:
        node = stack.pop()
        if node == goal3:
            return True
        for nb, _ in neighbours(grid, forbidden, node, corner_cutting, 1.0):
            if nb not in seen:
                seen.add(nb)
                stack.append(nb)
    return False


def weighted_neighbours(grid, forbidden, node, corner_cutting, planar, via, via_cost, penalty):
    """(neighbour, step cost) pairs out of node under weighted costs: planar[l] = (h, v, d)
    multipliers of layer l (a horizontal move changes the column only, vertical the row only;
    0 bans the class), a via between l and l+1 costs via[l] (via_cost if via is None), and
    entering a cell adds penalty[cell] (penalty: None or a (layers, rows, cols) array)."""
    l = node[0]
    h, v, d = planar[l]
    for nb, w in neighbours(grid, forbidden, node, corner_cutting, via_cost):
        if nb[0] != l:
            w = float(via_cost) if via is None else float(via[min(l, nb[0])])
        elif nb[1] != node[1] and nb[2] != node[2]:
            if d == 0:
                continue
            w = d * ROOT2
        elif nb[1] == node[1]:
            if h == 0:
                continue
            w = float(h)
        else:
            if v == 0:
                continue
            w = float(v)
        if penalty is not None:
            w += float(penalty[nb])
        yield nb, w


def weighted_dijkstra(blocked, starts, goals, *, corner_cutting=False, forbidden=None, via_cost=1.0,
                      planar=None, via=None, penalty=None):
    """Optimal weighted cost from the nearest of `starts` to the nearest of `goals` (each a cell
    or a sequence of cells), or None. planar: one (h, v, d) triple per layer (default all 1);
    via: one integer per layer pair, the cost of its vias (default: every via costs
    `via_cost`); penalty: an array of blocked's shape."""
    ndim, grid, forbidden = _norm(blocked, forbidden)
    L = grid.shape[0]
    planar = [(1, 1, 1)] * L if planar is None else list(planar)
    via = None if via is None else list(via)
    if penalty is not None:
        penalty = np.asarray(penalty)
        penalty = penalty if penalty.ndim == 3 else penalty[None]
    goal_set = set(_cells(goals, ndim))
    dist = {}
    heap = []
    for s in _cells(starts, ndim):
        if s not in dist:
            dist[s] = 0.0
            heap.append((0.0, s))
    heapq.heapify(heap)
    done = set()
    while heap:
        d, node = heapq.heappop(heap)
        if node in done:
            continue
        if node in goal_set:
            return d
        done.add(node)
        for nb, w in weighted_neighbours(grid, forbidden, node, corner_cutting, planar, via, via_cost, penalty):
            nd = d + w
            if nb not in done and nd < dist.get(nb, math.inf):
                dist[nb] = nd
                heapq.heappush(heap, (nd, nb))
    return None
