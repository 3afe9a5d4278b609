"""ERA*'s lookup tables: the 28 incremental detour-penalty matrices, held exactly.

For a current node C and the goal G at relative position (dx, dy) = (col_G - col_C,
row_G - row_C), moving to the neighbour N = C + (dr, dc) adds

    D(N) - D(C) = dist(C, N) + h(N) - h(C)

to the detour penalty, where h is the octile distance. Every such increment is
p + q*sqrt(2) with small integers p, q (one of 0, 2 - sqrt2, sqrt2, 2*sqrt2 - 2, 2, 2*sqrt2),
so the tables store (p, q) pairs and the search keeps D exact.

The increment depends on (dx, dy) only through the signs of dx, dy and |dx| - |dy| and
whether |dx|, |dy| or ||dx| - |dy|| equal 1; those features select one of 28 distinct
matrices (`PENALTY_PQ`), found here by enumeration, not typed in by hand.
"""

from __future__ import annotations

import numpy as np

# planar moves, same numbering as era_route.grid: k -> (dr, dc)
_DIRS = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))


def octile_pq(dx: int, dy: int) -> tuple[int, int]:
    """Octile distance of (dx, dy) as (p, q): p + q*sqrt(2)."""
    a, b = abs(dx), abs(dy)
    lo, hi = min(a, b), max(a, b)
    return hi - lo, lo


def feature_code(dx: int, dy: int) -> int:
    """Index (0..215) of the features that decide the increment matrix for goal offset (dx, dy)."""
    a, b = abs(dx), abs(dy)
    sx = (dx > 0) - (dx < 0)
    sy = (dy > 0) - (dy < 0)
    sab = (a > b) - (a < b)
    code = ((sx + 1) * 3 + (sy + 1)) * 3 + (sab + 1)
    return ((code * 2 + (a == 1)) * 2 + (b == 1)) * 2 + (abs(a - b) == 1)


def increment_matrix(dx: int, dy: int) -> np.ndarray:
    """The 3x3 (p, q) increment matrix [dr + 1, dc + 1] for goal offset (dx, dy), by definition."""
    hp, hq = octile_pq(dx, dy)
    m = np.zeros((3, 3, 2), dtype=np.int64)
    for dr, dc in _DIRS:
        diag = dr != 0 and dc != 0
        np_, nq = octile_pq(dx - dc, dy - dr)
        m[dr + 1, dc + 1] = (int(not diag) + np_ - hp, int(diag) + nq - hq)
    return m


def _build(span: int = 6) -> tuple[np.ndarray, np.ndarray]:
    matrices: list[np.ndarray] = []
    lut = np.full(216, -1, dtype=np.int64)
    for dx in range(-span, span + 1):
        for dy in range(-span, span + 1):
            if dx == 0 and dy == 0:
                continue
            m = increment_matrix(dx, dy)
            for i, known in enumerate(matrices):
                if np.array_equal(known, m):
                    case = i
                    break
            else:
                matrices.append(m)
                case = len(matrices) - 1
            code = feature_code(dx, dy)
            if lut[code] == -1:
                lut[code] = case
            elif lut[code] != case:  # the feature set would not decide the matrix
                raise AssertionError(f"feature code {code} is ambiguous at ({dx}, {dy})")
    # (0, 0): a node right above or below the goal on another layer (planar: the goal
    # itself, never expanded). Not one of the paper's 28; the kernels get it as case 28.
    lut[feature_code(0, 0)] = len(matrices)
    return np.stack(matrices), lut


PENALTY_PQ, CASE_OF_CODE = _build()
"""PENALTY_PQ: int64 (28, 3, 3, 2), [case, dr + 1, dc + 1] -> (p, q): the paper's matrices.
CASE_OF_CODE: int64 (216,), feature_code(dx, dy) -> case (28 for dx = dy = 0)."""

_KERNEL_PQ = np.concatenate([PENALTY_PQ, increment_matrix(0, 0)[None]])
# the increments by move number k, for the kernels: INC_P[case, k], INC_Q[case, k], 29 cases
INC_P = np.ascontiguousarray(
    np.array([[_KERNEL_PQ[c, dr + 1, dc + 1, 0] for dr, dc in _DIRS] for c in range(len(_KERNEL_PQ))],
             dtype=np.int32))
INC_Q = np.ascontiguousarray(
    np.array([[_KERNEL_PQ[c, dr + 1, dc + 1, 1] for dr, dc in _DIRS] for c in range(len(_KERNEL_PQ))],
             dtype=np.int32))


def case_of(dx: int, dy: int) -> int:
    """Which of the 28 matrices applies when the goal is at (dx, dy) != (0, 0) from the
    current node (28 for (0, 0): the goal's own row and column on another layer)."""
    return int(CASE_OF_CODE[feature_code(dx, dy)])
