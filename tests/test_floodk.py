"""The escape flood fill (`floodk.escaping`, used by `Router._escaping`) against the plain
numpy fixpoint it replaced, and the pocket flood (`floodk.pocket`, used by
`ripup.could_free`) against a fixpoint of its own, on random windows with random obstacles
and forbidden moves."""

from __future__ import annotations

import numpy as np
import pytest

from era_route.floodk import escaping, pocket
from era_route.grid import DIRS, DOWN, UP


def shifted(k: int, h: int, w: int) -> tuple[tuple, tuple]:
    """(src, dst): the slices of a (layers, h, w) array whose nodes are one planar move k
    apart, src + d_k = dst."""
    dr, dc = int(DIRS[k, 0]), int(DIRS[k, 1])
    src = (slice(None), slice(max(-dr, 0), h - max(dr, 0)), slice(max(-dc, 0), w - max(dc, 0)))
    dst = (slice(None), slice(max(dr, 0), h - max(-dr, 0)), slice(max(dc, 0), w - max(-dc, 0)))
    return src, dst


def escaping_reference(free: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """The rim's free nodes, then every free node whose allowed move leads to a reached
    node, until nothing changes (whole-array shifts)."""
    reach = np.zeros_like(free)
    reach[:, [0, -1], :] = free[:, [0, -1], :]
    reach[:, :, [0, -1]] |= free[:, :, [0, -1]]
    h, w = free.shape[1:]
    while True:
        new = reach.copy()
        for k in range(8):
            src, dst = shifted(k, h, w)
            new[src] |= reach[dst] & free[src] & (((fb[src] >> k) & 1) == 0)
        new[:-1] |= reach[1:] & free[:-1] & (((fb[:-1] >> UP) & 1) == 0)
        new[1:] |= reach[:-1] & free[1:] & (((fb[1:] >> DOWN) & 1) == 0)
        if (new == reach).all():
            return reach
        reach = new


def random_window(rng, dense: float) -> tuple[np.ndarray, np.ndarray]:
    """(free, forbidden) of a random window of 1-3 layers and 1-13 rows and columns, with
    between `dense` and 0.7 of its nodes blocked and random forbidden moves."""
    L, h, w = int(rng.integers(1, 4)), int(rng.integers(1, 14)), int(rng.integers(1, 14))
    free = rng.random((L, h, w)) > rng.uniform(dense, 0.7)
    fb = (rng.integers(0, 1 << 10, size=(L, h, w)) & rng.integers(0, 1 << 10, size=(L, h, w))).astype(np.uint16)
    return free, fb


@pytest.mark.parametrize("seed", range(40))
def test_escaping_matches_the_fixpoint(seed):
    rng = np.random.default_rng(seed)
    free, fb = random_window(rng, 0.2)
    got = escaping(free, fb)
    want = escaping_reference(free, fb)
    assert got.dtype == np.bool_ and got.shape == free.shape
    assert (got == want).all()
    assert not (got & ~free).any()


def test_a_walled_pocket_does_not_escape():
    free = np.ones((2, 7, 7), dtype=bool)
    free[0, 1:6, 1:6] = False
    free[0, 3, 3] = True  # a pocket on layer 0, walled in
    fb = np.zeros(free.shape, dtype=np.uint16)
    fb[0, 3, 3] = 1 << UP  # and its via up is forbidden
    fb[1, 3, 3] = 1 << DOWN
    assert not escaping(free, fb)[0, 3, 3]
    fb[0, 3, 3] = 0  # the via up allowed: out through layer 1
    assert escaping(free, fb)[0, 3, 3]
    assert escaping(free, fb)[1].all()


def pocket_reference(free: np.ndarray, fb: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """The seeds, then every free node one allowed step (either way) from a reached node,
    until nothing changes."""
    L, h, w = free.shape
    seen = np.zeros_like(free)
    seen.reshape(-1)[seeds] = True
    while True:
        new = seen.copy()
        for k in range(8):
            src, dst = shifted(k, h, w)
            ok = (((fb[src] >> k) & 1) == 0) | (((fb[dst] >> ((k + 4) % 8)) & 1) == 0)
            new[dst] |= seen[src] & free[dst] & ok
        up = (((fb[:-1] >> UP) & 1) == 0) | (((fb[1:] >> DOWN) & 1) == 0)
        new[1:] |= seen[:-1] & free[1:] & up
        new[:-1] |= seen[1:] & free[:-1] & up
        if (new == seen).all():
            return seen
        seen = new


@pytest.mark.parametrize("seed", range(40))
def test_pocket_matches_the_fixpoint(seed):
    rng = np.random.default_rng(seed)
    free, fb = random_window(rng, 0.3)
    L, h, w = free.shape
    seeds = rng.choice(L * h * w, size=min(int(rng.integers(1, 4)), L * h * w), replace=False).astype(np.int64)
    want = pocket_reference(free, fb, seeds)
    no_rim = np.array([-1, h, -1, w])  # every side on the grid's edge: the whole component
    got, open_ = pocket(free, fb, seeds, no_rim)
    assert not open_ and (got == want).all()
    rim = np.array([0, h - 1, 0, w - 1])  # a window inside a larger grid
    got, open_ = pocket(free, fb, seeds, rim)
    rows = np.nonzero(want.any(axis=(0, 2)))[0]
    cols = np.nonzero(want.any(axis=(0, 1)))[0]
    assert open_ == bool(rows.min() == 0 or rows.max() == h - 1 or cols.min() == 0 or cols.max() == w - 1)
    if not open_:
        assert (got == want).all()
    assert not (got & ~want).any()  # stopped early, it saw a part of the pocket


def test_a_walled_pocket_is_closed():
    free = np.ones((2, 7, 7), dtype=bool)
    free[0, 1:6, 1:6] = False
    free[0, 3, 3] = True  # a pocket on layer 0, walled in
    fb = np.zeros(free.shape, dtype=np.uint16)
    fb[0, 3, 3] = 1 << UP  # its via up forbidden at both ends
    fb[1, 3, 3] = 1 << DOWN
    rim = np.array([0, 6, 0, 6])
    seen, open_ = pocket(free, fb, np.array([3 * 7 + 3]), rim)
    assert not open_ and seen.sum() == 1
    fb[1, 3, 3] = 0  # allowed from above: a wire can come down into it
    seen, open_ = pocket(free, fb, np.array([3 * 7 + 3]), rim)
    assert open_
