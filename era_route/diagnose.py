"""Why a net fails: its route with every other net's wires ignored, and the routed nets in
the way of that route. Part of the router (it reads and, for the wire-free routes, briefly
switches the `Router`'s grid), kept apart because it answers a question, not a route.

When a net fails, it is routed once more with no wires on the grid (obstacles and pin
reservations only, `wire_free_routes`): no path there means "no path at all"; otherwise the
routed nets whose halos that path crosses (`blockers`) are the ones in its way. Rip-up also
asks for the nets in the way of the route that crosses as few wires as it can
(`crossing_blockers`), usually fewer.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING, Iterator

import numpy as np

from .halo import stamp_checked_path
from .raster import path_moves

if TYPE_CHECKING:
    from .router import Router

# what a route that may cross routed wires pays per node of their halos it enters
# (`crossing_blockers`), against 1 per grid step: crossing a wire's halo of a few nodes
# costs a detour of some tens of steps
CROSS_PENALTY = 8


@contextmanager
def _without_wires(router: "Router", box: tuple[int, int, int, int] | None = None
                   ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Within the `with`, the router's searcher holds the grid without any net's wires
    (obstacles and pin reservations: base | pins) in rows [r0, r1) x cols [c0, c1) of
    `box` on every layer (None: the whole grid), and yields that state without pins (for
    `Router._release`); after, the grid with wires again. Work proportional to the box,
    each way."""
    srch = router.searcher
    # the free-space labels do not hold here (`Router._apart`); not set back after: a later
    # `_release` sets it, and until then the labels are only not used
    router._released = None
    r0, r1, c0, c1 = (0, router.shape[1], 0, router.shape[2]) if box is None else box
    w = (slice(None), slice(r0, r1), slice(c0, c1))
    pins = router._owner[w] != 0
    np.bitwise_or(router.base_blocked[w], pins, out=srch.blocked[w])
    np.bitwise_or(router.base_forb[w], router._pin_forb[w], out=srch.forbidden[w])
    try:
        yield router.base_blocked, router.base_forb
    finally:
        np.bitwise_or(router.hard_blocked[w], pins, out=srch.blocked[w])
        np.bitwise_or(router.hard_forb[w], router._pin_forb[w], out=srch.forbidden[w])


def _tree_without_wires(router: "Router", i: int, base) -> tuple[list, int, str | None]:
    """`Router._grow_tree` of net i inside `_without_wires` (its own pins released)."""
    router._release(i, True, hard=base)
    try:  # a searcher passed explicitly: a grid without wires
        return router._grow_tree(router.design.nets[i], router.sites[i], router.searcher)
    finally:
        router._release(i, False, hard=base)


def wire_free_routes(router: "Router", nets: list[int]) -> None:
    """Route each of `nets` (not yet known) with every other net's wires ignored
    (obstacles and pin reservations still apply), into `ghost_paths[i]` = (paths, None)
    or (None, why not). These routes never change, so each is searched once. All of
    them share one switch of the searcher's whole grid (`_without_wires`: work
    proportional to the grid, once per batch: once per rip-up pass at most).
    Under rip-up's work limit (`router.work_left`), a net whose search ran out of it gets
    no route (not even "none": that is not known) and the later ones are not searched."""
    todo = [i for i in nets if i not in router.ghost_paths and not any(s.problem for s in router.sites[i])]
    if not todo:
        return
    with _without_wires(router) as base:
        for i in todo:
            if router.work_left is not None and router.work_left <= 1:
                break
            paths, expanded, reason = _tree_without_wires(router, i, base)
            router.diagnose_expanded += expanded
            if reason is not None and router.work_left is not None and router.work_left <= 1:
                break  # cut short by the work limit: unknown
            router.ghost_paths[i] = (None, reason) if reason is not None else (paths, None)
            router.ghost_work[i] = expanded


def wire_penalty(router: "Router", box: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Per grid node, CROSS_PENALTY where routed wires alone block it or forbid a move out
    of it (their halos; not the obstacles, die edge or pins), in rows [r0, r1) x cols
    [c0, c1) of `box` (None: everywhere), else 0: the price `crossing_blockers` pays to
    enter it. The zeros cost nothing until touched (a fresh array), so the work is
    proportional to the box."""
    r0, r1, c0, c1 = (0, router.shape[1], 0, router.shape[2]) if box is None else box
    w = (slice(None), slice(r0, r1), slice(c0, c1))
    out = np.zeros(router.shape, dtype=np.uint8)
    crossable = np.greater(router.hard_blocked[w], router.base_blocked[w])
    crossable |= np.not_equal(router.hard_forb[w], router.base_forb[w])
    np.multiply(crossable, CROSS_PENALTY, out=out[w], dtype=np.uint8)
    return out


def _search_box(router: "Router", i: int) -> tuple[int, int, int, int] | None:
    """Rows [r0, r1) x cols [c0, c1) that hold net i's pins and their halos, grown by the
    margin of the widest window its searches may take (`Router.max_windows`); None (the
    whole grid) when they may take the whole grid."""
    from .router import WINDOW_MARGINS

    if router.max_windows is None:
        return None
    _, R, C = router.shape
    flat = np.concatenate([router._halo_nodes[i], router._halo_forb[i]]
                          + [np.ravel_multi_index(tuple(s.nodes.T), router.shape) for s in router.sites[i]])
    _, rows, cols = np.unravel_index(flat.astype(np.int64), router.shape)
    lo = np.array([rows.min(), cols.min()])
    hi = np.array([rows.max(), cols.max()]) + 1
    least, times = WINDOW_MARGINS[min(router.max_windows, len(WINDOW_MARGINS)) - 1]
    m = max(least, int(np.ceil(times * int((hi - lo).max())))) + 1
    return (int(max(lo[0] - m, 0)), int(min(hi[0] + m, R)), int(max(lo[1] - m, 0)), int(min(hi[1] + m, C)))


def crossing_blockers(router: "Router", i: int) -> tuple[list[int], list] | None:
    """(nets, paths): net i's cheapest route found when routed wires may be crossed, at
    CROSS_PENALTY per node of their halos entered (`wire_penalty`), and the routed nets
    in its way: a route that crosses as few wires as it can, for not too long a detour,
    so usually fewer nets than the shortest wire-free route crosses (`explain`). None
    when there is no such route (or rip-up's work limit stopped it). The wires are taken
    out (and priced) only in `_search_box`: beyond it they block, as always. Work: one
    weighted search of the net's tree, and work proportional to the box."""
    if any(s.problem for s in router.sites[i]):
        return None
    box = _search_box(router, i)
    router.penalty = wire_penalty(router, box)
    try:
        with _without_wires(router, box) as base:
            paths, expanded, reason = _tree_without_wires(router, i, base)
    finally:
        router.penalty = None
    router.diagnose_expanded += expanded
    return None if reason is not None else (blockers(router, paths, exclude=i), paths)


def blockers(router: "Router", paths: list[np.ndarray], exclude: int = -1) -> list[int]:
    """Routed nets (in routing order) whose halo the paths enter: a node they block, or
    a move (or via) they forbid, is used by the paths. Each candidate (a routed net
    registered in a tile the paths pass) is stamped into arrays over the part of its
    bounding box (plus the halo's reach) that the paths' own bounding box overlaps: all
    of its halo the paths can meet, and never more than the paths' extent."""
    router._ensure_index()
    L, R, C = router.shape
    cells = np.concatenate(paths)
    steps = []  # (layer, row, col, move) of every step, both ways
    for p in paths:
        if len(p) < 2:
            continue
        ks, _ = path_moves(p)
        back = np.where(ks < 8, (ks + 4) % 8, 17 - ks)
        steps += [np.column_stack([p[:-1], ks]), np.column_stack([p[1:], back])]
    steps = np.concatenate(steps) if steps else np.zeros((0, 4), dtype=np.int64)
    (gr0, gc0), (gr1, gc1) = cells[:, 1:].min(axis=0), cells[:, 1:].max(axis=0) + 1
    hit = []
    for j in router._nets_in(router._tiles_of(paths, 0)):
        if j == exclude:
            continue
        mine = np.concatenate(router.paths[j])
        r0, c0 = np.maximum(mine[:, 1:].min(axis=0) - router.reach, (gr0, gc0))
        r1, c1 = np.minimum(mine[:, 1:].max(axis=0) + router.reach + 1, (gr1, gc1))
        if r1 <= r0 or c1 <= c0:
            continue
        sb = np.zeros((L, r1 - r0, c1 - c0), dtype=bool)
        sf = np.zeros((L, r1 - r0, c1 - c0), dtype=np.uint16)
        shift = np.array([0, r0, c0])
        window = np.array([[0, r1 - r0, 0, c1 - c0]], dtype=np.int64)
        for path in router.paths[j]:  # its halo, in window coordinates: the parts that reach it
            stamp_checked_path(np.ascontiguousarray(path - shift), router.stencils, sb, sf, window)
        inn = (cells[:, 1] >= r0) & (cells[:, 1] < r1) & (cells[:, 2] >= c0) & (cells[:, 2] < c1)
        c = cells[inn] - shift
        sin = (steps[:, 1] >= r0) & (steps[:, 1] < r1) & (steps[:, 2] >= c0) & (steps[:, 2] < c1)
        m = steps[sin]
        if sb[c[:, 0], c[:, 1], c[:, 2]].any() or \
                ((sf[m[:, 0], m[:, 1] - r0, m[:, 2] - c0] >> m[:, 3].astype(np.uint16)) & 1).any():
            hit.append(j)
    rank = {net: k for k, net in enumerate(router.order_idx)}
    return sorted(hit, key=rank.__getitem__)

def explain(router: "Router", i: int) -> list[int] | None:
    """Why failed net i fails, into its result: "no path at all" (None), or the routed
    nets in the way of its wire-free route (their indices). None, the reason unchanged,
    when rip-up's work limit stopped the wire-free route."""
    res = router.results[i]
    res.blocked_by = []
    bad = [site.problem for site in router.sites[i] if site.problem]
    if bad:  # a pin that cannot reach the grid
        res.reason = f"no path at all: {bad[0]}"
        return None
    wire_free_routes(router, [i])
    if i not in router.ghost_paths:
        return None
    ghost, why = router.ghost_paths[i]
    if ghost is None:
        res.reason = f"no path at all, even with the other nets' wires ignored: {why}"
        return None
    hit = blockers(router, ghost, exclude=i)
    res.blocked_by = [router.design.nets[j].name for j in hit]
    if hit:
        res.reason = (f"blocked by already-routed net{'s' if len(hit) > 1 else ''} "
                      f"{', '.join(res.blocked_by)} (with other nets' wires ignored it routes, "
                      f"through their wires)")
    return hit
