"""Stamping a routed path's halo into the grid: a Numba kernel over `raster.Stencils`.

`raster.path_halo` is the reference (numpy, returns index arrays); `stamp_path` applies the
same stencils in place, without temporaries, because the router does it for every net.
The stencils are packed into one offset table (`pack`) so the kernel takes plain arrays.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from . import grid
from .raster import Stencils

NUMBA_OPTS = dict(cache=True, nogil=True)
_DR = np.ascontiguousarray(grid.DIRS[:, 0])
_DC = np.ascontiguousarray(grid.DIRS[:, 1])
# the via move bits as literals of this module: numba freezes globals into its on-disk cache,
# which is refreshed when this file changes, not when grid.py does
UP, DOWN = 8, 9
assert (UP, DOWN) == (grid.UP, grid.DOWN)
_ALL = np.zeros((0, 4), dtype=np.int64)  # no boxes: stamp the whole path
_NO_TILES = np.zeros((0, 0), dtype=np.bool_)  # no tile mask

# stencil ids in the packed table: per layer l from l * _PER_LAYER (seg_nodes[k], seg_moves[k],
# seg_vias[side][k], node_nodes, node_moves, node_vias[side], end_nodes[i], end_moves[i],
# end_vias[side][i]); per via pair j from L * _PER_LAYER + j * _PER_PAIR (per metal t = 0, 1:
# nodes, moves, vias[side]; then the cuts)
SEG_NODES, SEG_MOVES, SEG_VIAS, NODE_NODES, NODE_MOVES, NODE_VIAS = 0, 8, 16, 32, 33, 34
END_NODES, END_MOVES, END_VIAS = 36, 40, 44
_PER_LAYER = 52
_PER_METAL, _CUTS, _PER_PAIR = 4, 8, 9


@lru_cache(maxsize=16)
def pack(stencils: Stencils) -> tuple[np.ndarray, np.ndarray]:
    """(off (n, 3) int64 rows (dr, dc, k), start (ids + 1,) int64): stencil `i` is
    off[start[i]:start[i + 1]]; node and via stencils carry k = -1."""
    parts: list[np.ndarray] = []
    empty = np.zeros((0, 3), dtype=np.int64)

    def nodes(a):
        a = np.asarray(a, dtype=np.int64).reshape(-1, 2)
        return np.concatenate([a, np.full((len(a), 1), -1, dtype=np.int64)], axis=1)

    def moves(a):
        return np.asarray(a, dtype=np.int64).reshape(-1, 3)

    for ls in stencils.layers:
        parts += [nodes(ls.seg_nodes[k]) for k in range(8)]
        parts += [moves(ls.seg_moves[k]) for k in range(8)]
        parts += [nodes(ls.seg_vias[side][k]) for side in range(2) for k in range(8)]
        parts += [nodes(ls.node_nodes), moves(ls.node_moves), nodes(ls.node_vias[0]), nodes(ls.node_vias[1])]
        if ls.end_nodes:
            parts += [nodes(a) for a in ls.end_nodes] + [moves(a) for a in ls.end_moves]
            parts += [nodes(ls.end_vias[side][i]) for side in range(2) for i in range(4)]
        else:
            parts += [empty] * 16
    for j, pair in enumerate(stencils.vias):
        for t in range(2):
            if pair is None:
                parts += [empty] * _PER_METAL
            else:
                ms = pair[t]
                parts += [nodes(ms.nodes), moves(ms.moves), nodes(ms.vias[0]), nodes(ms.vias[1])]
        parts.append(nodes(stencils.cuts[j]))
    start = np.zeros(len(parts) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(p) for p in parts])
    return np.ascontiguousarray(np.concatenate(parts)), start


@njit(**NUMBA_OPTS)
def _block(sid, lay, r, c, off, start, blocked, blocked2):
    R = blocked.shape[1]
    C = blocked.shape[2]
    for i in range(start[sid], start[sid + 1]):
        rr = r + off[i, 0]
        cc = c + off[i, 1]
        if 0 <= rr < R and 0 <= cc < C:
            blocked[lay, rr, cc] = True
            blocked2[lay, rr, cc] = True


@njit(**NUMBA_OPTS)
def _forbid(sid, lay, r, c, off, start, forb, forb2, dr, dc):
    R = forb.shape[1]
    C = forb.shape[2]
    for i in range(start[sid], start[sid + 1]):
        rr = r + off[i, 0]
        cc = c + off[i, 1]
        k = off[i, 2]
        er = rr + dr[k]
        ec = cc + dc[k]
        if 0 <= rr < R and 0 <= cc < C and 0 <= er < R and 0 <= ec < C:
            bit = np.uint16(1 << k)
            forb[lay, rr, cc] |= bit
            forb2[lay, rr, cc] |= bit


@njit(**NUMBA_OPTS)
def _vias(sid, i, r, c, off, start, forb, forb2):
    """Forbid the via between layers i and i + 1 at each stencil position."""
    R = forb.shape[1]
    C = forb.shape[2]
    up = np.uint16(1 << UP)
    down = np.uint16(1 << DOWN)
    for n in range(start[sid], start[sid + 1]):
        rr = r + off[n, 0]
        cc = c + off[n, 1]
        if 0 <= rr < R and 0 <= cc < C:
            forb[i, rr, cc] |= up
            forb2[i, rr, cc] |= up
            forb[i + 1, rr, cc] |= down
            forb2[i + 1, rr, cc] |= down


@njit(**NUMBA_OPTS)
def _wire(nodes_id, moves_id, below_id, above_id, lay, r, c, off, start, forb, forb2, blocked, blocked2,
          dr, dc, L):
    """A layer stencil set at a node: its nodes, its moves, and its via sites on the pair
    below and the pair above the layer."""
    _block(nodes_id, lay, r, c, off, start, blocked, blocked2)
    _forbid(moves_id, lay, r, c, off, start, forb, forb2, dr, dc)
    if lay >= 1:
        _vias(below_id, lay - 1, r, c, off, start, forb, forb2)
    if lay < L - 1:
        _vias(above_id, lay, r, c, off, start, forb, forb2)


@njit(**NUMBA_OPTS)
def _end(lay, r, c, off, start, forb, forb2, blocked, blocked2, dr, dc, L):
    """The round wire end at a node: the single-node stencils."""
    b = lay * _PER_LAYER
    _wire(b + NODE_NODES, b + NODE_MOVES, b + NODE_VIAS, b + NODE_VIAS + 1, lay, r, c, off, start, forb, forb2,
          blocked, blocked2, dr, dc, L)


@njit(**NUMBA_OPTS)
def _move(path, s, dr, dc):
    """The planar move from path[s] to path[s + 1], or -1 for a via."""
    if path[s, 0] != path[s + 1, 0]:
        return -1
    ddr = path[s + 1, 1] - path[s, 1]
    ddc = path[s + 1, 2] - path[s, 2]
    for m in range(8):
        if dr[m] == ddr and dc[m] == ddc:
            return m
    return -1


@njit(**NUMBA_OPTS)
def _flat_end(lay, r, c, k, off, start, forb, forb2, blocked, blocked2, dr, dc, L):
    """The front of the flat end at a node of a wire whose move out of it would be k."""
    b = lay * _PER_LAYER + k // 2
    _wire(b + END_NODES, b + END_MOVES, b + END_VIAS, b + END_VIAS + 4, lay, r, c, off, start, forb, forb2,
          blocked, blocked2, dr, dc, L)


@njit(**NUMBA_OPTS)
def _near(path, s, boxes, tiles, tile, reach):
    """Whether path node s lies within `reach` of one of the (m, 4) boxes (r0, r1, c0, c1),
    or, with `tiles` (a bool mask over the tile x tile tiles of the grid; reach <= tile),
    of a marked tile: only the 3 x 3 tiles around the node's own can be that near. With
    neither, every node does."""
    r, c = path[s, 1], path[s, 2]
    if tiles.shape[0] > 0:
        tr, tc = r // tile, c // tile
        for ar in range(max(tr - 1, 0), min(tr + 2, tiles.shape[0])):
            if not ar * tile - reach <= r < ar * tile + tile + reach:
                continue
            for ac in range(max(tc - 1, 0), min(tc + 2, tiles.shape[1])):
                if tiles[ar, ac] and ac * tile - reach <= c < ac * tile + tile + reach:
                    return True
        return False
    if boxes.shape[0] == 0:
        return True
    for b in range(boxes.shape[0]):
        if boxes[b, 0] - reach <= r < boxes[b, 1] + reach and boxes[b, 2] - reach <= c < boxes[b, 3] + reach:
            return True
    return False


@njit(**NUMBA_OPTS)
def _stamp(path, boxes, tiles, tile, reach, off, start, blocked, forb, blocked2, forb2, dr, dc):
    L = blocked.shape[0]
    n = path.shape[0]
    if n == 1 and _near(path, 0, boxes, tiles, tile, reach):
        _end(path[0, 0], path[0, 1], path[0, 2], off, start, forb, forb2, blocked, blocked2, dr, dc, L)
    if n >= 2:  # the flat ends of an orthogonal first and last piece
        k = _move(path, 0, dr, dc)
        if k >= 0 and k % 2 == 0 and _near(path, 0, boxes, tiles, tile, reach):
            _flat_end(path[0, 0], path[0, 1], path[0, 2], (k + 4) % 8, off, start, forb, forb2,
                      blocked, blocked2, dr, dc, L)
        k = _move(path, n - 2, dr, dc)
        if k >= 0 and k % 2 == 0 and _near(path, n - 1, boxes, tiles, tile, reach):
            _flat_end(path[n - 1, 0], path[n - 1, 1], path[n - 1, 2], k, off, start, forb, forb2,
                      blocked, blocked2, dr, dc, L)
    for s in range(n - 1):
        if not _near(path, s, boxes, tiles, tile, reach):  # every stencil of step s lies within reach of node s
            continue
        la, ra, ca = path[s, 0], path[s, 1], path[s, 2]
        lb = path[s + 1, 0]
        k = _move(path, s, dr, dc)
        if k >= 0:  # a planar segment along move k
            b = la * _PER_LAYER + k
            _wire(b + SEG_NODES, b + SEG_MOVES, b + SEG_VIAS, b + SEG_VIAS + 8, la, ra, ca, off, start, forb, forb2,
                  blocked, blocked2, dr, dc, L)
        else:  # a via: its metal on both layers, its cut, and the wire ends there
            j = min(la, lb)
            pair = L * _PER_LAYER + j * _PER_PAIR
            for t in range(2):
                lay = j + t
                b = pair + t * _PER_METAL
                _wire(b, b + 1, b + 2, b + 3, lay, ra, ca, off, start, forb, forb2, blocked, blocked2, dr, dc, L)
            _vias(pair + _CUTS, j, ra, ca, off, start, forb, forb2)
            _end(la, ra, ca, off, start, forb, forb2, blocked, blocked2, dr, dc, L)
            _end(lb, ra, ca, off, start, forb, forb2, blocked, blocked2, dr, dc, L)


def stamp_path(path: np.ndarray, stencils: Stencils, blocked: np.ndarray, forbidden: np.ndarray,
               blocked2: np.ndarray, forbidden2: np.ndarray) -> None:
    """Block, in both pairs of (layers, rows, cols) arrays, what the copper of a routed path
    ((n, 3) layer/row/col nodes, one move apart) blocks for other nets: the same as
    `raster.path_halo`, including the path's own nodes."""
    path = np.ascontiguousarray(path, dtype=np.int64).reshape(-1, 3)
    step = np.abs(np.diff(path, axis=0))
    planar = step[:, 0] == 0
    if (step.max(initial=0) > 1) or np.any(~planar & (step[:, 1:].sum(axis=1) != 0)):
        raise ValueError("a path step is not a move (planar 8-neighbour or a via in place)")
    if blocked.shape[0] != stencils.n_layers:
        raise ValueError(f"the stencils have {stencils.n_layers} layer(s), the grid {blocked.shape[0]}")
    for j in np.unique(np.minimum(path[:-1, 0], path[1:, 0])[~planar]).tolist():
        if j >= len(stencils.vias) or stencils.vias[j] is None:
            raise ValueError(f"no via for layers {j}-{j + 1}")
    off, start = pack(stencils)
    _stamp(path, _ALL, _NO_TILES, 1, 0, off, start, blocked, forbidden, blocked2, forbidden2, _DR, _DC)


def stamp_checked_path(path: np.ndarray, stencils: Stencils, blocked: np.ndarray, forbidden: np.ndarray,
                       boxes: np.ndarray | None = None, tiles: np.ndarray | None = None, tile: int = 1) -> None:
    """`stamp_path` into one pair of arrays, for a path that has been through `stamp_path`
    before (a contiguous int64 (n, 3) array of moves): no checks, no copies. Rip-up
    re-stamps the remaining nets with it, many times per net. With `boxes` ((m, 4) int64
    rows r0, r1, c0, c1), only the parts of the path whose halo can reach into a box are
    stamped (the rest of the grid already holds them: stamps are ORs); with `tiles` (a
    bool mask over the grid's `tile` x `tile` tiles, tile >= the halo's reach), likewise for
    the marked tiles, at a cost per node that does not grow with their number."""
    off, start = pack(stencils)
    if tiles is not None:
        _stamp(path, _ALL, tiles, tile, reach(stencils), off, start, blocked, forbidden, blocked, forbidden, _DR, _DC)
    elif boxes is None:
        _stamp(path, _ALL, _NO_TILES, 1, 0, off, start, blocked, forbidden, blocked, forbidden, _DR, _DC)
    else:
        _stamp(path, boxes, _NO_TILES, 1, reach(stencils), off, start, blocked, forbidden, blocked, forbidden,
               _DR, _DC)


@lru_cache(maxsize=16)
def reach(stencils: Stencils) -> int:
    """Rows or columns beyond which no stencil of a path node writes: its halo's extent + 1."""
    off, _ = pack(stencils)
    return int(np.abs(off[:, :2]).max(initial=0)) + 1


def warmup() -> None:
    """Compile (or load from cache) the stamping kernel on a tiny grid."""
    st = Stencils.build(1.0, 0.4, 0.4, [0.4])
    z = np.zeros((2, 3, 3), dtype=bool), np.zeros((2, 3, 3), dtype=np.uint16)
    # the router passes the searcher's grid as strided views of its padded arrays
    pb, pf = np.zeros((2, 5, 5), dtype=bool), np.zeros((2, 5, 5), dtype=np.uint16)
    stamp_path(np.array([[0, 1, 1], [1, 1, 1], [1, 1, 2]]), st, *z, pb[:, 1:-1, 1:-1], pf[:, 1:-1, 1:-1])
    stamp_checked_path(np.array([[0, 1, 1], [1, 1, 1], [1, 1, 2]]), st, *z)
    stamp_checked_path(np.array([[0, 1, 1], [1, 1, 1], [1, 1, 2]]), st, pb[:, 1:-1, 1:-1], pf[:, 1:-1, 1:-1])
    stamp_checked_path(np.array([[0, 1, 1], [1, 1, 1], [1, 1, 2]]), st, *z, np.array([[0, 1, 0, 1]]))
    stamp_checked_path(np.array([[0, 1, 1], [1, 1, 1], [1, 1, 2]]), st, *z, tiles=np.ones((1, 1), dtype=np.bool_),
                       tile=reach(st))
