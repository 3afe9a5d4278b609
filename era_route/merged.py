"""Merged-width spacing: a spacing table read on each net's *merged* copper, as the checkers
(`check._merged_wide`, `drc._routed_wide`) and DRC decks read it, kept by the router.

A 0.06 um wire that runs half over the side of its own 0.08 um pin merges with it into
copper 0.105 um wide; on ISPD 2018's Metal1 (0.1 um from a width of 0.1 um, 0.06 um below)
that copper needs 0.1 um to the next cell's pin, 0.075-0.095 um away. Whether a net's copper
is that wide depends on the turns of its path and its vias as much as on single moves (a
zigzag of 45-degree moves beside a pin is as wide as a straight run), so the router does not
forbid moves in advance: it routes the net, finds the wide parts of its merged copper that
come too close to copper the design put there (other nets' pins, obstacles:
`SetupCopper`), and routes the net again without the path nodes that make them
(`Router._route_tree`), keeping the tree with the fewest problems.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math

import numpy as np
import shapely
from shapely.geometry import LineString, box

from .model import Design
from .pins import PinSite, pin_rects, site_copper
from .tech import shifted, wide_part

if TYPE_CHECKING:
    from .router import Router

SQRT2 = math.sqrt(2.0)
TOL = 0.001  # um: the checkers' tolerance on spacing and width (`check.TOL`)
AREA_TOL = 1e-6  # um^2: a wide part reaching this little beyond the net's pins lies within them (`check.AREA_TOL`)


class SetupCopper:
    """Per layer, the copper the design itself puts down before any wire: every net's pin
    shapes (with the net's index) and the obstacles (net -1). A layer's tree is built when
    first asked for."""

    def __init__(self, design: Design) -> None:
        self.design = design
        self._trees: dict[int, tuple[shapely.STRtree, np.ndarray]] = {}

    def _tree(self, lay: int) -> tuple[shapely.STRtree, np.ndarray]:
        got = self._trees.get(lay)
        if got is None:
            d = self.design
            geoms, nets = [], []
            for i, net in enumerate(d.nets):
                for pin in net.pins:
                    for on, r in pin_rects(d, pin):
                        if on == lay:
                            geoms.append(box(*r))
                            nets.append(i)
            name = d.layers[lay].name
            for ob in d.obstacles:
                if ob.layer is None or ob.layer == name:
                    geoms.append(ob.polygon)
                    nets.append(-1)
            got = self._trees[lay] = (shapely.STRtree(geoms), np.array(nets, dtype=np.int64))
        return got

    def foreign_within(self, lay: int, geoms: np.ndarray, distance: float, net: int) -> np.ndarray:
        """Per geometry: whether copper of another net than `net`, or an obstacle, lies on
        layer `lay` closer than `distance` to it."""
        out = np.zeros(len(geoms), dtype=bool)
        if not len(geoms):
            return out
        tree, nets = self._tree(lay)
        if not len(nets):
            return out
        gi, ti = tree.query(geoms, predicate="dwithin", distance=distance)
        out[gi[nets[ti] != net]] = True
        return out


def table_rows(router: "Router", lay: int) -> list[tuple[float, float]]:
    """(width, spacing) of the rows of layer `lay`'s spacing table that ask more than the
    layer's spacing (at their longest parallel run: the reading that never misses one)."""
    lt = router.tech.layers[lay]
    t = lt.table
    if t is None:
        return []
    return [(wi, max(row)) for wi, row in zip(t.widths, t.spacings) if wi > 0 and max(row) > lt.spacing]


def _layer_copper(router: "Router", sites: list[PinSite], paths: list[np.ndarray], lay: int):
    """(pins' copper, routed copper as (geometry, path index, node slice) pieces) of one net
    on layer `lay`: its pins' shapes and access-via metal; its wires with square ends and
    mitred bends (which hold the DEF's flat ends and the GDS's round ones), its stubs, and
    the metal of its vias."""
    tech, g, design = router.tech, router.grid, router.design
    w = tech.layers[lay].width
    pins, wired = [], []
    for site in sites:
        for gm, centreline, on in site_copper(design, site):
            if on != lay:
                continue
            if centreline:  # a stub: routed copper of the pin's net
                wired.append((gm.buffer(w / 2.0, cap_style="square", join_style="mitre"), -1, None))
            else:
                pins.append(gm)
    for pi, path in enumerate(paths):
        on = np.flatnonzero(path[:, 0] == lay)
        if not len(on):
            continue
        for run in np.split(on, np.flatnonzero(np.diff(on) != 1) + 1):
            rc = path[run]
            xs, ys = g.xy(rc[:, 1], rc[:, 2])
            parts = []
            if len(rc) >= 2:
                parts.append(LineString(np.column_stack([xs, ys])).buffer(w / 2.0, cap_style="square",
                                                                          join_style="mitre"))
            for k, idx in enumerate(run.tolist()):
                for nb in (idx - 1, idx + 1):
                    if 0 <= nb < len(path) and path[nb, 0] != lay:
                        rect = tech.via(min(lay, int(path[nb, 0]))).metal(lay)
                        parts.append(box(*shifted(rect, float(xs[k]), float(ys[k]))))
            if parts:
                wired.append((shapely.union_all(parts), pi, run))
    return pins, wired


def _area_bound(router: "Router", sites: list[PinSite], paths: list[np.ndarray], lay: int) -> float:
    """An upper bound on the area of the copper `_layer_copper` builds for a net on layer
    `lay`: copper w wide needs w * w of it, so a net with less on the layer has no part
    that wide, and its geometry need not be built (sky130's tables start at 3 um straps).
    A wire is its length times its width, and per node at most 4 w^2 more for its ends and
    mitred bends; a via end adds its metal."""
    tech, design = router.tech, router.design
    w = tech.layers[lay].width
    total = 0.0
    for site in sites:
        for gm, centreline, on in site_copper(design, site):
            if on == lay:
                total += (gm.length + 2 * w) * w if centreline else gm.area
    via = max((abs(r[2] - r[0]) * abs(r[3] - r[1]) for r in (v.metal(lay) for _, v in tech.vias_on(lay))),
              default=0.0)
    for path in paths:
        on = path[:, 0] == lay
        if not on.any():
            continue
        d = np.abs(np.diff(path[:, 1:], axis=0))
        planar = on[1:] & on[:-1]
        length = float(np.where((d[:, 0] > 0) & (d[:, 1] > 0), SQRT2, 1.0)[planar].sum()) * router.grid.pitch
        ends = int(np.count_nonzero(on[1:] != on[:-1]))  # vias into and out of the layer
        total += length * w + 4 * w * w * int(on.sum()) + via * ends
    return total


def too_wide(router: "Router", i: int, sites: list[PinSite], paths: list[np.ndarray],
             setup: SetupCopper) -> tuple[int, np.ndarray]:
    """(count, nodes) for net i routed along `paths`: the wide parts of its merged copper,
    per layer with a spacing table and per row of it, that reach beyond the net's pins and
    lie closer than the row's spacing to another net's pin or an obstacle; and the (layer,
    row, col) path nodes whose copper makes them (within half a wire width of them; of a
    run, those outside the net's pins where there are any: the run may still start at its
    pin's entry node, and leave it another way)."""
    found = 0
    nodes: list[np.ndarray] = []
    layers = sorted({int(v) for p in paths for v in np.unique(p[:, 0])})
    for lay in layers:
        rows = table_rows(router, lay)
        if not rows or _area_bound(router, sites, paths, lay) < (min(wi for wi, _ in rows) - 2 * TOL) ** 2:
            continue
        pins, wired = _layer_copper(router, sites, paths, lay)
        if not wired:
            continue
        pin_union = shapely.union_all(pins) if pins else None
        merged = shapely.union_all([gm for gm, _, _ in wired] + pins)
        pieces = np.array(list(merged.geoms) if hasattr(merged, "geoms") else [merged], dtype=object)
        w = router.tech.layers[lay].width
        for wi, s in rows:
            b = shapely.bounds(pieces)
            cand = pieces[np.minimum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]) >= wi - 2 * TOL]
            if not len(cand):
                continue
            wide = shapely.get_parts(wide_part(cand, wi, TOL))
            wide = wide[~shapely.is_empty(wide)]
            if not len(wide):
                continue
            if pin_union is not None:  # a wide part within the net's pins is the design's
                beyond = shapely.area(shapely.difference(wide, pin_union)) > AREA_TOL
                wide = wide[beyond]
            bad = wide[setup.foreign_within(lay, wide, s - TOL, i)]
            if not len(bad):
                continue
            found += len(bad)
            grown = shapely.buffer(bad, w / 2.0 + TOL)
            for gm, pi, run in wired:
                if pi < 0 or not shapely.intersects(gm, grown).any():
                    continue
                rc = paths[pi][run]
                xs, ys = router.grid.xy(rc[:, 1], rc[:, 2])
                pts = shapely.points(xs, ys)
                hit = np.zeros(len(rc), dtype=bool)
                for gb in grown:
                    hit |= shapely.intersects(gb, pts)
                if pin_union is not None:  # a node in the pin is an entry: leave it if others make the part
                    outside = hit & ~shapely.intersects(pin_union, pts)
                    hit = outside if outside.any() else hit
                nodes.append(rc[hit])
    out = np.unique(np.concatenate(nodes), axis=0) if nodes else np.zeros((0, 3), dtype=np.int64)
    return found, out.astype(np.int64).reshape(-1, 3)
