"""The routing grid: node <-> micrometre mapping and the move encoding shared by every layer.

Node (layer, row, col) sits at x = origin_x + col * pitch, y = origin_y + row * pitch on
`layers[layer]`; rows grow with y. Moves out of a node are numbered 0..9:

    k:   0    1    2    3    4    5    6    7    8      9
    dr:  0   +1   +1   +1    0   -1   -1   -1   (via   (via
    dc: +1   +1    0   -1   -1   -1    0   +1    up)    down)

Odd planar k are the 45-degree (diagonal) moves; the move opposite to planar k is (k + 4) % 8,
8 and 9 are each other's opposite. A forbidden-move mask is a uint16 per node whose bit k
forbids leaving that node by move k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import Design

DIRS = np.array(
    [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)], dtype=np.int64
)
UP, DOWN = 8, 9
N_MOVES = 10


def opposite(k: int) -> int:
    """The move that undoes move k."""
    if k >= 8:
        return 17 - k
    return (k + 4) % 8


@dataclass(frozen=True)
class GridGeometry:
    """Where the nodes of a design are, in um."""

    layers: int
    rows: int
    cols: int
    pitch: float
    origin: tuple[float, float]

    @classmethod
    def of(cls, design: Design) -> "GridGeometry":
        x0, y0, x1, y1 = design.die
        ox, oy = design.grid.origin
        p = design.grid.pitch
        # nodes from the origin up to the die's far edge (1e-9 guards 0.1 * 3 style sums)
        cols = int(math.floor((x1 - ox) / p + 1e-9)) + 1
        rows = int(math.floor((y1 - oy) / p + 1e-9)) + 1
        return cls(len(design.layers), max(rows, 0), max(cols, 0), p, (ox, oy))

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.layers, self.rows, self.cols)

    def xy(self, row, col):
        """Node centre(s) in um; works on scalars and arrays."""
        return (self.origin[0] + np.asarray(col) * self.pitch,
                self.origin[1] + np.asarray(row) * self.pitch)

    def nearest(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the node nearest to (x, y), clamped into the grid."""
        col = int(round((x - self.origin[0]) / self.pitch))
        row = int(round((y - self.origin[1]) / self.pitch))
        return (min(max(row, 0), self.rows - 1), min(max(col, 0), self.cols - 1))

    def index_window(self, x0: float, y0: float, x1: float, y1: float) -> tuple[int, int, int, int]:
        """Row/col ranges [r0, r1) x [c0, c1) of nodes whose centres lie in the box, clamped."""
        c0 = max(int(math.ceil((x0 - self.origin[0]) / self.pitch - 1e-9)), 0)
        c1 = min(int(math.floor((x1 - self.origin[0]) / self.pitch + 1e-9)) + 1, self.cols)
        r0 = max(int(math.ceil((y0 - self.origin[1]) / self.pitch - 1e-9)), 0)
        r1 = min(int(math.floor((y1 - self.origin[1]) / self.pitch + 1e-9)) + 1, self.rows)
        return r0, max(r1, r0), c0, max(c1, c0)
