"""Via shapes: after routing, a routed via whose metal makes a rule problem takes another
shape of its via where that clears the problem.

The router draws every grid via as its pair's via (ISPD 2018's VIA12_1C: a horizontal pad
on Metal1), and its stencils reserve room for that shape. Where the pad merges with the
net's pin or wires into copper wide enough for a spacing-table row that the copper around
it does not keep (`era_route.merged`), the LEF's other vias of the pair (VIA12_1C_V, whose
Metal1 pad is vertical) may stay narrow. This pass tries them, last, when no net is routed
any more: a shape is kept only when the net's rule problems fall (`WideCopper.check`, which
also counts other nets' wide copper the new pad comes near), no piece of its copper drops
below a layer's minimum area that did not before, and its metal keeps, on each layer where
it differs, the layer's spacing and end-of-line spacing (both ways) from all foreign copper
(other nets' routed copper, pins, obstacles) and a spacing-table row's spacing from the
parts of foreign pins and obstacles at least that row wide (`_clear`). Only shapes with the same cut that reach
no further from the via centre than the pair's via are tried, so the router's bounds on a
node's copper (`merged._node_reach`, `minarea._pad_reach`) still hold.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import box

from .merged import TOL, table_rows
from .minarea import MIN_AREA_MARGIN, _pieces, path_vias
from .pins import used_sites
from .result import Via
from .tech import ViaTech, eol_fronts, line_end_front, line_ends, merge, shifted, wide_part

if TYPE_CHECKING:
    from .router import Router

NEAR = 2  # nodes: the vias tried are those this close (rows, columns) to a problem's nodes


def _fits(v: ViaTech, alt: ViaTech) -> bool:
    """Whether `alt` may stand in for the pair's via `v`: the same cut, and metal that
    reaches no further from the centre (corner, and each side) and covers no more area."""
    if alt.cut != v.cut:
        return False
    for a, b in ((alt.bottom, v.bottom), (alt.top, v.top)):
        if math.hypot(max(abs(a[0]), abs(a[2])), max(abs(a[1]), abs(a[3]))) > \
                math.hypot(max(abs(b[0]), abs(b[2])), max(abs(b[1]), abs(b[3]))) + 1e-12:
            return False
        if max(abs(c) for c in a) > max(abs(c) for c in b) + 1e-12:
            return False
        if (a[2] - a[0]) * (a[3] - a[1]) > (b[2] - b[0]) * (b[3] - b[1]) + 1e-12:
            return False
    return True


def _clear(router: "Router", i: int, lay: int, rect) -> bool:
    """Whether via metal `rect` (absolute) of net i on layer `lay` keeps from every other
    net's copper and the obstacles: the layer's spacing; each spacing-table row's spacing
    from the parts of their pins and the obstacles at least that row wide (by each net's
    merged shapes); and end-of-line spacing both ways: nothing of theirs in front of the
    metal's short edges (each taken as a line end), and the metal in front of none of their
    line ends (`_line_ends`, on each net's merged copper near it)."""
    lt = router.tech.layers[lay]
    rule = lt.end_of_line
    pad = box(*rect)
    rows = table_rows(router, lay)
    dmax = max([lt.spacing] + [s for _, s in rows] + ([rule.spacing + rule.within] if rule else []))
    tree, nets = router.wide.setup._tree(lay)
    hit = tree.query(pad, predicate="dwithin", distance=dmax) if len(nets) else np.zeros(0, dtype=np.int64)
    hit = hit[nets[hit] != i]
    geoms, owners = tree.geometries[hit], nets[hit]
    # their pins and the obstacles near, each net's merged, then other nets' routed copper
    # near (one group: different nets' copper never overlaps)
    groups = [merge(geoms[owners == j]) for j in np.unique(owners)]
    routed = router.wide._routed_near(i, lay, pad, dmax)
    for wi, s in rows:  # their pins and the obstacles as wide as a row
        for wide in wide_part(np.array(groups, dtype=object), wi, TOL):
            if not wide.is_empty and float(shapely.distance(pad, wide)) < s - TOL:
                return False
    if routed:
        groups.append(merge(routed))
    if not groups:
        return True
    arr = np.array(groups, dtype=object)
    if float(shapely.distance(pad, arr).min()) < lt.spacing - TOL:
        return False
    if rule is None:
        return True
    fronts = [box(*f) for f in eol_fronts(rect, rule)]
    if fronts and shapely.intersects(np.array(fronts, dtype=object)[:, None], arr[None, :]).any():
        return False
    for merged in groups:  # their line ends facing the pad
        for part in getattr(merged, "geoms", [merged]):
            if part.geom_type == "Polygon" and any(front.intersects(pad) for front in _line_ends(part, rule)):
                return False
    return True


def _line_ends(part, rule) -> list:
    """The end-of-line fronts of polygon `part`: in front of each of its line ends (edges
    shorter than `rule.width` whose two corners turn outward by EOL_TURN or more), the edge
    widened by `rule.within` each side and pushed out by `rule.spacing`."""
    return [line_end_front(a, b, rule.within, rule.spacing) for a, b in line_ends(part, rule.width, EOL_TURN)]


EOL_TURN = 44.0  # degrees: a corner turning outward this much bounds a line end (the checkers
# ask 90: more line ends here only makes the test stricter)


def _short(router: "Router", i: int, paths: list[np.ndarray], layers: set[int]) -> int:
    """Pieces of net i's copper on `layers` below their layer's minimum area."""
    sites = used_sites(router.sites[i], paths)
    out = 0
    for lay in sorted(layers):
        need = router.tech.layers[lay].min_area
        if need:
            area = need * MIN_AREA_MARGIN
            out += sum(1 for part, _ in _pieces(router, sites, paths, lay, area) if part.area < area)
    return out


def _count(router: "Router", i: int, paths: list[np.ndarray]):
    """(merged-width problems, path nodes that make them, wide parts) of net i now."""
    return router.wide.check(i, used_sites(router.sites[i], paths), paths)


def reshape_vias(router: "Router") -> tuple[int, int, int]:
    """Try the other shapes of the vias near each routed net's rule problems (nets in
    index order, vias in path order, shapes in the order of `Tech.shapes`); keep the
    first shape that lowers the net's problems and passes the tests in the module
    docstring, then recount the nets with problems (other nets' wide copper may have
    moved away). Returns (vias changed, rule problems before, after)."""
    tech, g = router.tech, router.grid
    before = sum(r.problems for r in router.results if r is not None and r.status == "routed")
    changed = 0
    for i in sorted(router.problem_at):
        where, shorts = router.problem_at[i]
        paths = router.paths[i]
        if paths is None or not len(where):
            continue
        found, makers, parts = _count(router, i, paths)
        if not found:
            continue
        moved = False
        for path in paths:
            for lo, r, c in path_vias(path):
                v = tech.via(lo)
                alts = [a for a in tech.shapes(lo)[1:] if _fits(v, a)]
                if not alts or found == 0:
                    continue
                if np.abs(where[:, 1:] - np.array([r, c])).max(axis=1).min() > NEAR:
                    continue
                x, y = (float(t) for t in g.xy(r, c))
                key = (lo, r, c)
                old = router.via_alt.get(key, 0)
                cur = tech.via(lo, old)
                for a in alts:
                    if a.alt == old:
                        continue
                    diff = {lay for lay in (lo, lo + 1) if a.metal(lay) != cur.metal(lay)}
                    if not all(_clear(router, i, lay, shifted(a.metal(lay), x, y)) for lay in sorted(diff)):
                        continue
                    short0 = _short(router, i, paths, diff)
                    router.via_alt[key] = a.alt
                    got = _count(router, i, paths)
                    if got[0] < found and _short(router, i, paths, diff) <= short0:
                        found, makers, parts = got
                        changed += 1
                        moved = True
                        old, cur = a.alt, a
                        break
                    if old:
                        router.via_alt[key] = old
                    else:
                        del router.via_alt[key]
        if moved:
            router.wide.remove(i)
            router.wide.commit(i, paths, parts)
            res = router.results[i]
            res.vias = [_reshaped(router, via) for via in res.vias]
            res.problems = min(res.problems, shorts + found)  # never more (`Router.recount`)
            if res.problems:
                router.problem_at[i] = (np.unique(makers, axis=0) if len(makers) else where, shorts)
            else:
                del router.problem_at[i]
    for i in sorted(router.problem_at):
        router.recount(i)
    after = sum(r.problems for r in router.results if r is not None and r.status == "routed")
    return changed, before, after


def _reshaped(router: "Router", via: Via) -> Via:
    """`via` with the shape `router.via_alt` gives its grid node (a grid via only)."""
    row, col = router.grid.nearest(via.x, via.y)
    x, y = router.grid.xy(row, col)
    if float(x) != via.x or float(y) != via.y:
        return via  # off the grid: a pin-access via, whose shape the pin chose
    alt = router.via_alt.get((via.index, int(row), int(col)))
    return via if alt is None or alt == via.alt else Via(via.index, via.x, via.y, alt)
