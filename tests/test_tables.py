"""ERA*'s 28 lookup matrices, checked against the definition computed here in floats."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from era_route import tables
from era_route.grid import DIRS
from era_route.tables import CASE_OF_CODE, INC_P, INC_Q, PENALTY_PQ, case_of

ROOT2 = math.sqrt(2.0)
ALLOWED_PQ = {(0, 0), (2, -1), (0, 1), (-2, 2), (2, 0), (0, 2)}
SPAN = 50


def octile(dx: int, dy: int) -> float:
    a, b = abs(dx), abs(dy)
    return (max(a, b) - min(a, b)) + ROOT2 * min(a, b)


def increment(dx: int, dy: int, dr: int, dc: int) -> float:
    """dist(C, N) + h(N) - h(C) for N = C + (dr, dc), goal at (dx, dy) = (col, row) offset from C."""
    dist = ROOT2 if (dr and dc) else 1.0
    return dist + octile(dx - dc, dy - dr) - octile(dx, dy)


def offsets(span=SPAN):
    return [(dx, dy) for dx in range(-span, span + 1) for dy in range(-span, span + 1) if (dx, dy) != (0, 0)]


def test_exactly_28_distinct_matrices():
    assert PENALTY_PQ.shape == (28, 3, 3, 2)
    distinct = {m.tobytes() for m in np.ascontiguousarray(PENALTY_PQ)}
    assert len(distinct) == 28
    # and every one of them is used by some goal offset
    used = {case_of(dx, dy) for dx, dy in offsets(6)}
    assert used == set(range(28))


def test_every_offset_up_to_50_matches_definition():
    worst = 0.0
    for dx, dy in offsets():
        c = case_of(dx, dy)
        assert 0 <= c < 28, (dx, dy, c)
        m = PENALTY_PQ[c]
        assert tuple(m[1, 1]) == (0, 0)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == 0 and dc == 0:
                    continue
                p, q = (int(v) for v in m[dr + 1, dc + 1])
                assert (p, q) in ALLOWED_PQ, (dx, dy, dr, dc, p, q)
                want = increment(dx, dy, dr, dc)
                diff = abs(p + q * ROOT2 - want)
                worst = max(worst, diff)
                assert diff < 1e-12, (dx, dy, dr, dc, p, q, want)
    assert worst < 1e-12


def test_all_six_values_occur():
    seen = set()
    for m in PENALTY_PQ:
        for dr in range(3):
            for dc in range(3):
                if (dr, dc) != (1, 1):
                    seen.add(tuple(int(v) for v in m[dr, dc]))
    assert seen == ALLOWED_PQ


@settings(deadline=None, max_examples=300)
@given(st.integers(-10**6, 10**6), st.integers(-10**6, 10**6))
def test_far_offsets_exact(dx, dy):
    """Far from the goal the case must still be right; checked exactly in (p, q) form."""
    if (dx, dy) == (0, 0):
        return
    m = PENALTY_PQ[case_of(dx, dy)]

    def oct_pq(x, y):
        a, b = abs(x), abs(y)
        return max(a, b) - min(a, b), min(a, b)

    hp, hq = oct_pq(dx, dy)
    for dr, dc in DIRS:
        dr, dc = int(dr), int(dc)
        np_, nq = oct_pq(dx - dc, dy - dr)
        want = ((0 if dr and dc else 1) + np_ - hp, (1 if dr and dc else 0) + nq - hq)
        assert tuple(int(v) for v in m[dr + 1, dc + 1]) == want, (dx, dy, dr, dc)


def test_inc_tables_agree_with_penalty_pq():
    # the kernels' tables: the paper's 28 matrices plus case 28 for dx = dy = 0 (a node
    # right above or below the goal on another layer; found by a 2-layer ERA*/RA* mismatch)
    assert INC_P.shape == (29, 8) and INC_Q.shape == (29, 8)
    for c in range(28):
        for k, (dr, dc) in enumerate(DIRS):
            assert INC_P[c, k] == PENALTY_PQ[c, dr + 1, dc + 1, 0], (c, k)
            assert INC_Q[c, k] == PENALTY_PQ[c, dr + 1, dc + 1, 1], (c, k)
    assert case_of(0, 0) == 28
    for k, (dr, dc) in enumerate(DIRS):
        # at the goal's column h(C) = 0, so the increment is dist + h(N) = 2 * dist
        assert (INC_P[28, k], INC_Q[28, k]) == ((0, 2) if dr and dc else (2, 0)), k


def test_inc_tables_by_move_match_definition():
    """INC_P/INC_Q by move number k (grid.py numbering) against the float definition."""
    for dx, dy in offsets(12):
        c = case_of(dx, dy)
        for k, (dr, dc) in enumerate(DIRS):
            got = INC_P[c, k] + INC_Q[c, k] * ROOT2
            assert abs(got - increment(dx, dy, int(dr), int(dc))) < 1e-12, (dx, dy, k)


def test_case_lookup_is_total():
    """Every feature code reached by an offset maps to a valid case."""
    for dx, dy in offsets(8):
        code = tables.feature_code(dx, dy)
        assert 0 <= code < CASE_OF_CODE.shape[0]
        assert CASE_OF_CODE[code] >= 0


@pytest.mark.parametrize("dx,dy", [(1, 0), (0, 1), (-1, -1), (1, 2), (3, -2), (50, 49), (-7, 7), (0, -40)])
def test_move_toward_goal_costs_nothing(dx, dy):
    """The step (sign dy, sign dx) lies on an optimal octile route: it adds 0 detour penalty."""
    m = PENALTY_PQ[case_of(dx, dy)]
    sc = (dx > 0) - (dx < 0)
    sr = (dy > 0) - (dy < 0)
    assert tuple(int(v) for v in m[sr + 1, sc + 1]) == (0, 0)
