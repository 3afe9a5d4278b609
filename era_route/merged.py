"""Merged-width spacing: a spacing table read on each net's *merged* copper, as the checkers
(`check._merged_wide`, `drc._routed_wide`) and DRC decks read it, kept by the router.

A 0.06 um wire that runs half over the side of its own 0.08 um pin merges with it into
copper 0.105 um wide; on ISPD 2018's Metal1 (0.1 um from a width of 0.1 um, 0.06 um below)
that copper needs 0.1 um to the next cell's pin, 0.075-0.095 um away. Whether a net's copper
is that wide depends on the turns of its path and its vias as much as on single moves (a
zigzag of 45-degree moves beside a pin is as wide as a straight run), so the router does not
forbid moves in advance: it routes the net, finds the wide parts of its merged copper that
come too close to copper that was there before any wire (other nets' pins, obstacles:
`SetupCopper`) or to other nets' routed copper, and the places where its copper comes too
close to the wide parts of nets routed before (`WideCopper`), and routes the net again
without the path nodes that make them (`Router._route_tree`), keeping the tree with the
fewest problems.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import box

from .minarea import run_copper, wire_pieces
from .model import Design
from .pins import PinSite, pin_rects, site_copper
from .tech import Tech, merge, wide_part

if TYPE_CHECKING:
    from .router import Router

SQRT2 = math.sqrt(2.0)
TOL = 0.001  # um: the checkers' tolerance on spacing and width (`check.TOL`)
AREA_TOL = 1e-6  # um^2: a wide part reaching this little beyond the net's pins lies within them (`check.AREA_TOL`)


class SetupCopper:
    """Per layer, the copper that is there before any wire: every net's pin copper as the
    router joins it (with the net's index: its shapes, and where `sites` are given, its
    access vias' metal, stubs and area patches, `pins.site_copper`) and the obstacles (net
    -1). A layer's tree is built when first asked for (once the router has chosen every
    pin's access)."""

    def __init__(self, design: Design, sites: list[list[PinSite]] | None = None) -> None:
        self.design = design
        self.sites = sites
        self._trees: dict[int, tuple[shapely.STRtree, np.ndarray]] = {}

    def _tree(self, lay: int) -> tuple[shapely.STRtree, np.ndarray]:
        got = self._trees.get(lay)
        if got is None:
            d = self.design
            geoms, nets = [], []
            w = Tech.of(d).layers[lay].width
            for i, net in enumerate(d.nets):
                if self.sites is None:
                    for pin in net.pins:
                        for on, r in pin_rects(d, pin):
                            if on == lay:
                                geoms.append(box(*r))
                                nets.append(i)
                    continue
                for site in self.sites[i]:
                    for gm, centreline, on in site_copper(d, site):
                        if on == lay:
                            geoms.append(_stub_copper(gm, w) if centreline else gm)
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


def _path_copper(router: "Router", path: np.ndarray, lay: int, keep: np.ndarray | None = None) -> list:
    """(geometry, node slice) of each run of `path` on layer `lay` (of its nodes where `keep`
    is true, if given, with their neighbours along the path): the wire as the files draw it
    (`minarea.wire_pieces`), and the metal of the vias where the path leaves the layer."""
    w = router.tech.layers[lay].width
    on = path[:, 0] == lay
    if keep is not None:
        near = keep.copy()
        near[1:] |= keep[:-1]
        near[:-1] |= keep[1:]
        on &= near
    idx = np.flatnonzero(on)
    out = []
    if not len(idx):
        return out
    for run in np.split(idx, np.flatnonzero(np.diff(idx) != 1) + 1):
        gm = run_copper(router, path, run, lay, cap="pieces")
        if gm is None:  # a single node, no via: its square end
            x, y = router.grid.xy(path[run[0], 1], path[run[0], 2])
            gm = shapely.Point(float(x), float(y)).buffer(w / 2.0, cap_style="square")
        out.append((gm, run))
    return out


def _layer_copper(router: "Router", sites: list[PinSite], paths: list[np.ndarray], lay: int):
    """(pins' copper, routed copper as (geometry, path index, node slice) pieces) of one net
    on layer `lay`: its pins' shapes and access-via metal; its wires (`_path_copper`) and
    stubs (path index -1)."""
    w = router.tech.layers[lay].width
    pins, wired = [], []
    for site in sites:
        for gm, centreline, on in site_copper(router.design, site):
            if on != lay:
                continue
            if centreline:  # a stub: routed copper of the pin's net
                wired.append((_stub_copper(gm, w), -1, None))
            else:
                pins.append(gm)
    for pi, path in enumerate(paths):
        wired += [(gm, pi, run) for gm, run in _path_copper(router, path, lay)]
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


class WideCopper:
    """Merged-width spacing for the router: the wide parts of each routed net's merged
    copper (by layer and tile of the router's net index), and the check a net's new tree
    must pass (`check`): each wide part of the tree, beyond the net's pins, at least a
    row's spacing from other nets' pins and obstacles (`SetupCopper`) and from other nets'
    routed copper; and the tree's copper that far from the wide parts of the nets routed
    before it."""

    def __init__(self, router: "Router") -> None:
        self.router = router
        self.setup = SetupCopper(router.design, router.sites)
        self._paths: dict[int, tuple[list, list]] = {}  # routed net -> (paths, [(layer, wide part, spacing)])
        self._removed: dict[int, tuple[list, list]] = {}  # the same of nets taken out, for `known`
        self._tiles: dict[tuple[int, int], set[int]] = {}  # router tile -> nets with wide parts there
        self._bounds: dict[int, list[tuple[int, int, int, int, int]]] = {}  # `_bounds_of`

    def _tiles_of(self, bounds, margin: float) -> list[tuple[int, int]]:
        g, T = self.router.grid, self.router.tile
        _, R, C = self.router.shape
        x0, y0, x1, y1 = bounds
        p = g.pitch
        ox, oy = g.origin
        ra = min(max(int(np.floor((y0 - margin - oy) / p)), 0), R - 1) // T
        rb = min(max(int(np.ceil((y1 + margin - oy) / p)), 0), R - 1) // T
        ca = min(max(int(np.floor((x0 - margin - ox) / p)), 0), C - 1) // T
        cb = min(max(int(np.ceil((x1 + margin - ox) / p)), 0), C - 1) // T
        return [(tr, tc) for tr in range(ra, rb + 1) for tc in range(ca, cb + 1)]

    def commit(self, i: int, paths: list[np.ndarray], parts: list[tuple[int, object, float]]) -> None:
        """Net i is routed along `paths` with these wide parts (`check`'s or `parts_of`)."""
        self._removed.pop(i, None)
        self._bounds.pop(i, None)
        self._paths[i] = (paths, parts)
        for lay, gm, s in parts:
            for t in self._tiles_of(gm.bounds, s):
                self._tiles.setdefault(t, set()).add(i)

    def remove(self, i: int) -> None:
        """Net i's copper is taken out (its wide parts are kept for `known` while its paths
        may come back, as rip-up's trials put them)."""
        paths, parts = self._paths.pop(i, (None, []))
        self._bounds.pop(i, None)
        for lay, gm, s in parts:
            for t in self._tiles_of(gm.bounds, s):
                got = self._tiles.get(t)
                if got is not None:
                    got.discard(i)
        if paths is not None:
            self._removed[i] = (paths, parts)

    def known(self, i: int, sites: list[PinSite], paths: list[np.ndarray]) -> list[tuple[int, object, float]]:
        """`parts_of` net i along `paths`: those it had when these same path arrays were
        last removed, else computed."""
        old = self._removed.pop(i, None)
        if old is not None and len(old[0]) == len(paths) and all(a is b for a, b in zip(old[0], paths)):
            return old[1]
        return self.parts_of(sites, paths)

    def _routed_near(self, i: int, lay: int, gm, s: float) -> list:
        """Other nets' routed copper on `lay` that may lie closer than s to `gm`."""
        router = self.router
        router._ensure_index()
        x0, y0, x1, y1 = gm.bounds
        reach = s + _node_reach(router, lay) + router.grid.pitch
        (ox, oy), p = router.grid.origin, router.grid.pitch
        # the rows and columns the test below can keep, one more each side (the paths' boxes
        # rule most paths out without it)
        ra, rb = math.floor((y0 - reach - oy) / p) - 1, math.ceil((y1 + reach - oy) / p) + 1
        ca, cb = math.floor((x0 - reach - ox) / p) - 1, math.ceil((x1 + reach - ox) / p) + 1
        out = []
        for j in router._nets_in(self._tiles_of(gm.bounds, reach)):
            if j == i or router.paths[j] is None:
                continue
            for path, (lays, r0, r1, c0, c1) in zip(router.paths[j], self._bounds_of(j)):
                if not (lays >> lay) & 1 or r1 < ra or r0 > rb or c1 < ca or c0 > cb:
                    continue
                xs, ys = router.grid.xy(path[:, 1], path[:, 2])
                keep = (path[:, 0] == lay) & (xs > x0 - reach) & (xs < x1 + reach) & (ys > y0 - reach) & (ys < y1 + reach)
                if keep.any():
                    out += [cop for cop, _ in _path_copper(router, path, lay, keep)]
        return out

    def _bounds_of(self, j: int) -> list[tuple[int, int, int, int, int]]:
        """(layer bits, first row, last row, first col, last col) of each path of routed net
        j (kept until the net is committed or removed again)."""
        got = self._bounds.get(j)
        if got is None:
            got = self._bounds[j] = [(int(np.bitwise_or.reduce(np.left_shift(1, p[:, 0]))), int(p[:, 1].min()),
                                      int(p[:, 1].max()), int(p[:, 2].min()), int(p[:, 2].max()))
                                     for p in self.router.paths[j]]
        return got

    def _wide(self, sites: list[PinSite], paths: list[np.ndarray], lay: int, rows):
        """(pins, wired, pin union, [(wide parts, spacing) per row]) of a net's copper on
        layer `lay` with table rows `rows`: the parts of its merged copper at least a row's
        width wide that reach beyond its pins. The geometry is built only where the
        copper's area could hold one (`_area_bound`); pins and wired are None if not."""
        router = self.router
        if _area_bound(router, sites, paths, lay) < (min(wi for wi, _ in rows) - 2 * TOL) ** 2:
            return None, None, None, []
        pins, wired = _layer_copper(router, sites, paths, lay)
        pin_union = merge(pins) if pins else None
        out = []
        if wired:
            merged = merge([gm for gm, _, _ in wired] + pins)
            pieces = np.array(list(merged.geoms) if hasattr(merged, "geoms") else [merged], dtype=object)
            b = shapely.bounds(pieces)
            for wi, s in rows:
                cand = pieces[np.minimum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]) >= wi - 2 * TOL]
                if not len(cand):
                    continue
                wide = shapely.get_parts(wide_part(cand, wi, TOL))
                wide = wide[~shapely.is_empty(wide)]
                if pin_union is not None and len(wide):  # a wide part within the net's pins is the design's
                    wide = wide[shapely.area(shapely.difference(wide, pin_union)) > AREA_TOL]
                if len(wide):
                    out.append((wide, s))
        return pins, wired, pin_union, out

    def parts_of(self, sites: list[PinSite], paths: list[np.ndarray]) -> list[tuple[int, object, float]]:
        """(layer, wide part, spacing) of a net's copper along `paths` (`commit` takes them)."""
        out = []
        for lay in sorted({int(v) for p in paths for v in np.unique(p[:, 0])}):
            rows = table_rows(self.router, lay)
            if rows:
                out += [(lay, gm, s) for wide, s in self._wide(sites, paths, lay, rows)[3] for gm in wide]
        return out

    def check(self, i: int, sites: list[PinSite], paths: list[np.ndarray]):
        """(count, nodes, parts) for net i routed along `paths`: how many wide parts of its
        merged copper (per layer with a spacing table and per row of it) reach beyond the
        net's pins and lie closer than the row's spacing to another net's pin, obstacle or
        routed copper, plus how many wide parts of other routed nets its copper comes that
        close to; the (layer, row, col) path nodes whose copper makes each (within a node's
        copper reach, `_node_reach`, of the wide part, or within the spacing and that reach
        of the other net's; of a run, those outside the net's pins where there are any: the
        run may still start at its pin's entry node, and leave it another way); and its
        wide parts (`parts_of`, for `commit`)."""
        router = self.router
        found = 0
        nodes: list[np.ndarray] = []
        mine: list[tuple[int, object, float]] = []
        for lay in sorted({int(v) for p in paths for v in np.unique(p[:, 0])}):
            rows = table_rows(router, lay)
            if not rows:
                continue
            pins, wired, pin_union, per_row = self._wide(sites, paths, lay, rows)
            for wide, s in per_row:
                mine += [(lay, gm, s) for gm in wide]
                bad = self.setup.foreign_within(lay, wide, s - TOL, i)
                for k in np.flatnonzero(~bad):
                    near = self._routed_near(i, lay, wide[k], s)
                    if near and float(shapely.distance(wide[k], shapely.union_all(near))) < s - TOL:
                        bad[k] = True
                if bad.any():
                    found += int(bad.sum())
                    nodes.append(_makers(router, paths, wired, pin_union, wide[bad], _node_reach(router, lay) + TOL))
            theirs = self._theirs_near(i, lay, paths)  # other nets' wide parts near this tree
            if not theirs:
                continue
            if wired is None:
                pins, wired = _layer_copper(router, sites, paths, lay)
                pin_union = merge(pins) if pins else None
            own = [(gm, pi, run) for gm, pi, run in wired if pi >= 0]
            if not own:
                continue
            cop = np.array([gm for gm, _, _ in own], dtype=object)
            for gm, s in theirs:
                if (shapely.distance(cop, gm) < s - TOL).any():
                    found += 1
                    nodes.append(_makers(router, paths, own, pin_union, np.array([gm], dtype=object),
                                         s + _node_reach(router, lay)))
        out = np.unique(np.concatenate(nodes), axis=0) if nodes else np.zeros((0, 3), dtype=np.int64)
        return found, out.astype(np.int64).reshape(-1, 3), mine

    def _theirs_near(self, i: int, lay: int, paths: list[np.ndarray]) -> list[tuple[object, float]]:
        """(wide part, spacing) of other routed nets on `lay` in the tiles of this tree."""
        if not self._tiles:
            return []
        T = self.router.tile
        n_cols = -(-self.router.shape[2] // T)
        tiles = set()
        for p in paths:
            on = p[p[:, 0] == lay]
            flat = np.unique(on[:, 1] // T * n_cols + on[:, 2] // T)  # (one 1-D unique, not rows)
            tiles |= {(int(t // n_cols), int(t % n_cols)) for t in flat.tolist()}
        nets = set()
        for t in tiles:
            nets |= self._tiles.get(t, set())
        nets.discard(i)
        return [(gm, s) for j in sorted(nets) for la, gm, s in self._paths[j][1] if la == lay]


def _stub_copper(line, w: float):
    """A stub's (or area patch's) copper from its centreline, as the files draw it."""
    xy = np.asarray(line.coords, dtype=float)
    if len(xy) < 2 or not line.length:
        return line.buffer(w / 2.0, cap_style="square", join_style="mitre")
    return wire_pieces(xy[:, 0], xy[:, 1], w)


def _node_reach(router: "Router", lay: int) -> float:
    """How far a path node's copper on layer `lay` reaches from the node, at most: the
    corner of a square wire end, or of the metal of a via there."""
    w = router.tech.layers[lay].width
    pads = [math.hypot(max(abs(r[0]), abs(r[2])), max(abs(r[1]), abs(r[3])))
            for r in (v.metal(lay) for _, v in router.tech.vias_on(lay))]
    return max([w / 2.0 * SQRT2] + pads)


def _makers(router: "Router", paths: list[np.ndarray], wired: list, pin_union, parts: np.ndarray,
            reach: float) -> np.ndarray:
    """The path nodes within `reach` of the geometries `parts`: of each run, those outside
    the net's pins where there are any."""
    grown = shapely.buffer(parts, reach)
    out = []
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
        out.append(rc[hit])
    return np.concatenate(out) if out else np.zeros((0, 3), dtype=np.int64)
