"""Pins on the grid: where a pin meets the grid (its entry nodes, or a stub to a node when
the pin is off the grid or too small for a node), and what its copper keeps other nets from.

`pin_site` picks the entry nodes or the stub; `StubClearance` keeps stubs clear of
obstacles, of other nets' pins and of the stubs already chosen; `pin_reservation` lists the
nodes, moves and via sites near a net's pin copper (the rules of each layer, era_route.tech),
which the router then blocks for every other net.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, box

from .grid import DOWN, UP, GridGeometry
from .model import Design, Pin
from .raster import near, via_sites
from .tech import Tech, rect_width


@dataclass
class PinSite:
    """Where a pin meets the grid: its entry nodes, and its copper for the halo."""

    pin: Pin
    layer: int
    nodes: np.ndarray  # (n, 3) layer/row/col entry nodes (a rect pin: every node inside)
    stub: tuple[tuple[float, float], ...] | None  # point pin -> its node: 1 or 2 orthogonal pieces
    problem: str | None = None


def stub_routes(x: float, y: float, nx: float, ny: float) -> list[tuple[tuple[float, float], ...]]:
    """The ways to run a stub from an off-grid pin (x, y) to its node (nx, ny): one straight
    piece when they share a row or column, else an L of a horizontal and a vertical piece
    (either way round). Orthogonal pieces keep the DEF inside the round-ended model (they
    end flat, extension 0), where a 45-degree piece would end in an octagon."""
    if round(x / 0.001) == round(nx / 0.001) or round(y / 0.001) == round(ny / 0.001):  # nm, as written
        return [((x, y), (nx, ny))]
    return [((x, y), (nx, y), (nx, ny)), ((x, y), (x, ny), (nx, ny))]


class StubClearance:
    """What a pin stub must keep clear of, per layer: obstacles, other nets' pins and the
    stubs already chosen for other nets (the same spacing rule as everywhere)."""

    TOL = 1e-6

    def __init__(self, design: Design) -> None:
        tech = Tech.of(design)
        names = [layer.name for layer in design.layers]
        self.geoms: list[list] = [[] for _ in names]
        self.clr: list[list[float]] = [[] for _ in names]
        self.owner: list[list[int]] = [[] for _ in names]  # -1: an obstacle
        for o in design.obstacles:
            ow = rect_width(o.polygon.bounds)
            for li in (range(len(names)) if o.layer is None else [names.index(o.layer)]):
                self._add(li, o.polygon, tech.clear_centre(li, ow), -1)
        for i, net in enumerate(design.nets):
            for pin in net.pins:
                li = names.index(pin.layer)
                for ln, r in pin.shapes:  # a pin of several shapes: all of them (main included)
                    lj = names.index(ln)
                    self._add(lj, box(*r), tech.clear_centre(lj, rect_width(r)), i)
                if pin.shapes:
                    continue
                if pin.rect is not None:
                    self._add(li, box(*pin.rect), tech.clear_centre(li, rect_width(pin.rect)), i)
                else:
                    self._add(li, Point(*pin.at), tech.centre_to_centre(li), i)
        self.trees = [shapely.STRtree(g) for g in self.geoms]
        self.w_s = [tech.centre_to_centre(li) for li in range(len(names))]
        self.reach = max([c for clr in self.clr for c in clr] + self.w_s)  # the largest clearance
        # stubs chosen so far, hashed by cells of `cell` um so a check looks only nearby
        self.cell = 4.0 * design.grid.pitch + self.reach
        self.stubs: dict[tuple[int, int, int], list[tuple[LineString, int]]] = {}

    def _cells(self, layer: int, geom, margin: float):
        x0, y0, x1, y1 = geom.bounds
        c = self.cell
        for ix in range(int(np.floor((x0 - margin) / c)), int(np.floor((x1 + margin) / c)) + 1):
            for iy in range(int(np.floor((y0 - margin) / c)), int(np.floor((y1 + margin) / c)) + 1):
                yield (layer, ix, iy)

    def _add(self, layer: int, geom, clearance: float, owner: int) -> None:
        self.geoms[layer].append(geom)
        self.clr[layer].append(clearance)
        self.owner[layer].append(owner)

    def clear(self, layer: int, stub, net: int) -> bool:
        """Whether a stub (centreline) of `net` on `layer` keeps its spacing."""
        for k in self.trees[layer].query(stub, predicate="dwithin", distance=self.reach):
            if self.owner[layer][k] != net and \
                    shapely.distance(stub, self.geoms[layer][k]) < self.clr[layer][k] - self.TOL:
                return False
        return all(owner == net or shapely.distance(stub, other) >= self.w_s[layer] - self.TOL
                   for key in self._cells(layer, stub, self.reach)
                   for other, owner in self.stubs.get(key, ()))

    def add_stub(self, layer: int, stub, net: int) -> None:
        for key in self._cells(layer, stub, 0.0):
            self.stubs.setdefault(key, []).append((stub, net))


def pin_site(design: Design, grid: GridGeometry, hard_blocked: np.ndarray, foreign: "StubClearance",
             net: int, pin: Pin) -> PinSite:
    """Entry nodes of a pin of net `net`: the free nodes (not `hard_blocked`) inside a rect
    pin; for a point pin (or a rect holding no free node) the nearest free node whose stub
    (one or two orthogonal pieces) keeps clear of obstacles and of other nets' pins and
    stubs (`foreign`, which records the stub chosen)."""
    d, g = design, grid
    layer = d.layer_index(pin.layer)
    if pin.shapes:  # several shapes, maybe on several layers: the free nodes inside any
        found = []
        for ln, r in pin.shapes:
            li = d.layer_index(ln)
            r0, r1, c0, c1 = g.index_window(*r)
            rr, cc = np.mgrid[r0:r1, c0:c1]
            rr, cc = rr.ravel(), cc.ravel()
            free = ~hard_blocked[li, rr, cc]
            found.append(np.stack([np.full(free.sum(), li), rr[free], cc[free]], axis=1))
        nodes = np.unique(np.concatenate(found).astype(np.int64), axis=0)
        if len(nodes):
            return PinSite(pin, layer, nodes, None)
    elif pin.rect is not None:
        r0, r1, c0, c1 = g.index_window(*pin.rect)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        rr, cc = rr.ravel(), cc.ravel()
        free = ~hard_blocked[layer, rr, cc]
        if free.any():
            nodes = np.stack([np.full(free.sum(), layer), rr[free], cc[free]], axis=1)
            return PinSite(pin, layer, nodes.astype(np.int64), None)
    x, y = pin.centre
    r, c = g.nearest(x, y)
    reach = 3
    rr, cc = np.mgrid[max(r - reach, 0):min(r + reach + 1, g.rows),
                      max(c - reach, 0):min(c + reach + 1, g.cols)]
    rr, cc = rr.ravel(), cc.ravel()
    free = ~hard_blocked[layer, rr, cc]
    rr, cc = rr[free], cc[free]
    xs, ys = g.xy(rr, cc)
    if pin.rect is not None:  # a rect too small for a node: the stub leaves its edge
        px = np.clip(xs, pin.rect[0], pin.rect[2])
        py = np.clip(ys, pin.rect[1], pin.rect[3])
    else:
        px, py = np.full(len(xs), x), np.full(len(ys), y)
    order = np.lexsort((cc, rr, np.hypot(xs - px, ys - py)))  # nearest first, ties by row/col
    for k in order:
        rr_k, cc_k = int(rr[k]), int(cc[k])
        nx, ny = float(xs[k]), float(ys[k])
        x, y = float(px[k]), float(py[k])
        if (nx, ny) == (x, y):
            return PinSite(pin, layer, np.array([[layer, rr_k, cc_k]], dtype=np.int64), None)
        for pts in stub_routes(x, y, nx, ny):
            stub = LineString(pts)
            if foreign.clear(layer, stub, net):
                foreign.add_stub(layer, stub, net)
                return PinSite(pin, layer, np.array([[layer, rr_k, cc_k]], dtype=np.int64), pts)
    cx, cy = pin.centre
    return PinSite(pin, layer, np.zeros((0, 3), dtype=np.int64), None,
                    f"pin {pin.path} at ({cx:g}, {cy:g}) has no free grid node within "
                    f"{reach} pitches that a stub can reach clear of obstacles and "
                    f"other nets' pins")

def pin_copper(site: PinSite):
    """(geometry, is_centreline) of a pin's copper on its layer."""
    pin = site.pin
    if pin.rect is not None and site.stub is None and len(site.nodes):
        return box(*pin.rect), False
    if site.stub is not None:
        return LineString(site.stub), True
    return Point(*pin.centre), True


def pin_reservation(design: Design, grid: GridGeometry, sites: list[PinSite]):
    """(flat node indices, flat move-start indices, move bits k) of everything too close to
    the copper of one net's pins (`sites`) for another net's wires or vias: nodes and
    planar moves by the wire rules of the pin's layer, via sites by the via metal on it."""
    tech = Tech.of(design)
    metal_sites = via_sites(tech)
    _, R, C = grid.shape
    RC = R * C
    nodes, mflat, mbits = [], [], []
    for site in sites:
        geom, centreline = pin_copper(site)
        if site.pin.shapes:  # every shape of the pin is its copper, and the stub if any
            geoms = [(box(*r), False, design.layer_index(ln)) for ln, r in site.pin.shapes]
            if site.stub is not None:
                geoms.append((geom, True, site.layer))
        elif site.pin.rect is not None and site.stub is not None:
            # a rect pin without a node inside: its box is copper too, joined by the stub
            geoms = [(box(*site.pin.rect), False, site.layer), (geom, True, site.layer)]
        else:
            geoms = [(geom, centreline, site.layer)]
        for gm, cl, lay in geoms:
            vias = metal_sites[lay]  # vias with metal on this layer
            if cl:  # a centreline (stub, point pin): keeps a wire's clearances
                clr, metal = tech.centre_to_centre(lay), tech.clear_centre(lay)
            else:  # copper (a pin shape) as wide as its shorter side
                width = rect_width(gm.bounds)
                clr, metal = tech.clear_centre(lay, width), tech.spacing(lay, width)
            got = near(gm, grid, clr, [(rect, metal) for _, rect in vias], octagon=tech.layers[lay].half)
            rr, cc = got.nodes
            nodes.append(lay * RC + rr * C + cc)
            mr, mc, mk = got.moves
            mflat.append(lay * RC + mr * C + mc)
            mbits.append(mk)
            for (j, _), (vr, vc) in zip(vias, got.squares):
                v = vr * C + vc
                mflat += [j * RC + v, (j + 1) * RC + v]
                mbits += [np.full(len(v), UP), np.full(len(v), DOWN)]
    node_idx = np.unique(np.concatenate(nodes)) if nodes else np.zeros(0, np.int64)
    if not mflat:
        return node_idx, np.zeros(0, np.int64), np.zeros(0, np.int64)
    return node_idx, np.concatenate(mflat).astype(np.int64), np.concatenate(mbits).astype(np.int64)
