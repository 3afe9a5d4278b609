"""Independent path validator shared by all the search tests.

Nothing here imports era_route: the move numbering and the cost model are restated from
era_route/grid.py's docstring so that a mistake there (or in `path_metrics`) is not
silently repeated here.

Moves out of a node, by number k (bit k of forbidden[cell] forbids leaving by move k):

    k:   0    1    2    3    4    5    6    7    8      9
    dr:  0   +1   +1   +1    0   -1   -1   -1   (via   (via
    dc: +1   +1    0   -1   -1   -1    0   +1    up)    down)

Costs: 1 per orthogonal move, sqrt(2) per diagonal, `via_cost` per layer change.
"""

from __future__ import annotations

import math

import numpy as np

ROOT2 = math.sqrt(2.0)

#: (dr, dc) -> planar move number
PLANAR_MOVE = {(0, 1): 0, (1, 1): 1, (1, 0): 2, (1, -1): 3, (0, -1): 4, (-1, -1): 5, (-1, 0): 6, (-1, 1): 7}
VIA_UP, VIA_DOWN = 8, 9


class PathCheck(tuple):
    """(length, vias) as returned by `validate_path`; `.cost` adds the via cost."""

    def __new__(cls, length: float, vias: int, cost: float):
        obj = super().__new__(cls, (length, vias))
        obj.cost = cost
        return obj

    @property
    def length(self) -> float:
        return self[0]

    @property
    def vias(self) -> int:
        return self[1]


def _as_3d(blocked):
    blocked = np.asarray(blocked)
    assert blocked.dtype == np.bool_, f"blocked must be bool, got {blocked.dtype}"
    assert blocked.ndim in (2, 3), blocked.shape
    return blocked.ndim, (blocked if blocked.ndim == 3 else blocked[None])


def _cell3(cell, ndim):
    t = tuple(int(v) for v in cell)
    assert len(t) == ndim, f"cell {t} does not have {ndim} coordinates"
    return t if ndim == 3 else (0,) + t


def _start_set(starts, ndim):
    arr = np.asarray(starts, dtype=np.int64)
    if arr.ndim == 1:
        arr = arr[None]
    assert arr.ndim == 2 and arr.shape[1] == ndim, f"bad starts {starts!r}"
    return {_cell3(c, ndim) for c in arr}


def validate_path(blocked, path_cells, starts, goal, *, corner_cutting=False, forbidden=None,
                  via_cost=1.0, simple=True) -> PathCheck:
    """Assert that `path_cells` is a legal path from one of `starts` (a cell or a sequence
    of cells) to `goal` on `blocked` (2-D rows x cols or 3-D layers x rows x cols, True =
    blocked), and return (length, vias) recomputed from the cells (`.cost` on the result
    is length + vias * via_cost).

    Checks: first cell is a start, last is the goal, every cell in the grid and free, each
    step is one planar 8-move on one layer or a via (same row/col, adjacent layer), no
    diagonal cuts a corner unless `corner_cutting` (both orthogonal neighbours must be
    free), no step leaves a cell by a move forbidden in `forbidden` (same shape as
    blocked, bit k = move k), and (if `simple`) no cell is visited twice.
    """
    ndim, grid = _as_3d(blocked)
    L, R, C = grid.shape
    cells = np.asarray(path_cells)
    assert cells.ndim == 2 and cells.shape[1] == ndim, f"path cells have shape {cells.shape}, want (n, {ndim})"
    assert len(cells) >= 1, "empty path"
    assert cells.dtype.kind in "iu", f"path cells dtype {cells.dtype}"
    if forbidden is not None:
        forbidden = np.asarray(forbidden)
        assert forbidden.shape == np.asarray(blocked).shape, (forbidden.shape, np.asarray(blocked).shape)
        forbidden = forbidden if forbidden.ndim == 3 else forbidden[None]

    pts = [_cell3(c, ndim) for c in cells]
    start_set = _start_set(starts, ndim)
    goal3 = _cell3(goal, ndim)
    assert pts[0] in start_set, f"path begins at {pts[0]}, not at a start {sorted(start_set)}"
    assert pts[-1] == goal3, f"path ends at {pts[-1]}, not at the goal {goal3}"

    for i, (l, r, c) in enumerate(pts):
        assert 0 <= l < L and 0 <= r < R and 0 <= c < C, f"cell {i} {pts[i]} outside grid {grid.shape}"
        assert not grid[l, r, c], f"cell {i} {pts[i]} is blocked"
    if simple:
        assert len(set(pts)) == len(pts), "path visits a cell twice"

    orth = diag = vias = 0
    for i in range(len(pts) - 1):
        (l0, r0, c0), (l1, r1, c1) = pts[i], pts[i + 1]
        dl, dr, dc = l1 - l0, r1 - r0, c1 - c0
        if dl != 0:
            assert abs(dl) == 1 and dr == 0 and dc == 0, f"step {i}: {pts[i]} -> {pts[i + 1]} is not a via"
            k = VIA_UP if dl == 1 else VIA_DOWN
            vias += 1
        else:
            assert (dr, dc) in PLANAR_MOVE, f"step {i}: {pts[i]} -> {pts[i + 1]} is not an 8-move"
            k = PLANAR_MOVE[(dr, dc)]
            if dr != 0 and dc != 0:
                if not corner_cutting:
                    assert not grid[l0, r0 + dr, c0] and not grid[l0, r0, c0 + dc], (
                        f"step {i}: diagonal {pts[i]} -> {pts[i + 1]} cuts a corner")
                diag += 1
            else:
                orth += 1
        if forbidden is not None:
            assert not (int(forbidden[l0, r0, c0]) >> k) & 1, (
                f"step {i}: move {k} out of {pts[i]} is forbidden (mask {int(forbidden[l0, r0, c0]):#x})")
    length = orth + diag * ROOT2
    return PathCheck(length, vias, length + vias * float(via_cost))


def check_result(result, blocked, starts, goal, *, corner_cutting=False, forbidden=None, via_cost=1.0,
                 tol=1e-9) -> PathCheck | None:
    """Validate an era_route `Path` result: a found path must pass `validate_path` and its
    length / vias / cost must match the recomputed ones; a not-found result must be empty.
    Returns the PathCheck, or None when not found."""
    if not result.found:
        assert len(result.cells) == 0, "not-found result with cells"
        assert result.status in ("unreachable", "limit"), result.status
        return None
    assert result.status == "found", result.status
    chk = validate_path(blocked, result.cells, starts, goal, corner_cutting=corner_cutting,
                        forbidden=forbidden, via_cost=via_cost)
    assert abs(result.length - chk.length) < tol, (result.length, chk.length)
    assert result.vias == chk.vias, (result.vias, chk.vias)
    assert abs(result.cost - chk.cost) < tol * max(1.0, chk.cost), (result.cost, chk.cost)
    return chk


def check_cost(algorithm: str, cost: float, optimum: float, tol: float = 1e-9) -> None:
    """A* must reach the optimum; the relaxed searches (ERA*, RA*) are never shorter."""
    if algorithm == "astar":
        assert abs(cost - optimum) < tol, (cost, optimum)
    else:
        assert cost >= optimum - tol, (cost, optimum)


def weighted_path_cost(path_cells, *, planar, via=None, via_cost=0.0, penalty=None) -> float:
    """The weighted cost of a path (already checked by `validate_path`), from its cells alone:
    planar[l] = (h, v, d) multipliers of layer l (h: the column changes, v: the row changes,
    d * sqrt(2): both), a via between l and l+1 costs via[l] (via_cost if via is None), entering a cell adds
    penalty[cell]. Asserts that no step uses a class whose multiplier is 0 (banned)."""
    cells = np.asarray(path_cells)
    pts = [tuple(int(v) for v in c) for c in cells]
    pts = pts if cells.shape[1] == 3 else [(0,) + p for p in pts]
    pen = None if penalty is None else np.asarray(penalty)
    if pen is not None and pen.ndim == 2:
        pen = pen[None]
    total = 0.0
    for i in range(len(pts) - 1):
        (l0, r0, c0), (l1, r1, c1) = pts[i], pts[i + 1]
        if l0 != l1:
            total += float(via[min(l0, l1)]) if via is not None else float(via_cost)
        else:
            h, v, d = planar[l0]
            m = d if (r0 != r1 and c0 != c1) else (h if r0 == r1 else v)
            assert m != 0, f"step {i}: {pts[i]} -> {pts[i + 1]} uses a banned move class on layer {l0}"
            total += m * ROOT2 if (r0 != r1 and c0 != c1) else float(m)
        if pen is not None:
            total += float(pen[pts[i + 1]])
    return total
