"""The technology every stage reads: per-layer wire rules and per-pair vias, resolved.

`Tech.of(design)` turns the design model's layers and vias (where a layer may leave its
width or spacing to `Rules`, and a via may be the `size` square shorthand) into one frozen
description with every value filled in. The rasteriser, the stencils, pin reservations and
stubs, the router, the checker and the writers look rules up here, and nowhere else:

* `Tech.layers[l]`: width, spacing (and spacing table), allowed moves of layer l;
* `Tech.via(j)`: the via joining layers j and j+1 (one way to find a pair's via), with its
  bottom-metal, cut and top-metal rectangles;
* the clearance formulas (the one place each is written down):
  - a wire centreline on layer l against foreign copper or an obstacle of width W:
    ``clear_centre(l, W) = spacing(l, W) + w_l / 2``;
  - two wire centrelines on layer l: ``centre_to_centre(l) = w_l + spacing(l)``;
  - a copper rectangle (via metal, pin) against foreign copper of width W:
    ``spacing(l, W)``;
  - end-of-line spacing (LEF ``SPACING ... ENDOFLINE ... WITHIN``): no foreign copper
    overlaps the front of a line end (`eol_fronts`): the edge widened by `within` on both
    sides and pushed out by the EOL spacing.

Spacing between two shapes follows the wider one (LEF SPACINGTABLE rows are by width);
`spacing(l, W)` is the rule for a shape of width W against the layer's own wires and
vias, so the router's routed copper uses `routed_spacing(l)`, the rule among the widest
copper it draws on the layer (wire or via metal).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.geometry.polygon

from .errors import DesignError
from .model import Design, EndOfLine, Layer, Rect, SpacingTable, ViaDef


@dataclass(frozen=True)
class LayerTech:
    """One routing layer with its rules resolved."""

    index: int
    name: str
    gds: tuple[int, int]
    width: float
    spacing: float  # for shapes no wider than the widest routed copper on the layer
    directions: str
    direction: str | None
    table: SpacingTable | None
    min_area: float | None = None  # checked; the router grows short pieces (era_route.minarea)
    end_of_line: EndOfLine | None = None  # honoured at via metal and pins (`eol_fronts`)
    wrong_way_cost: int | None = None  # a move across `direction` costs this many times its length

    @property
    def half(self) -> float:
        return self.width / 2.0

    def spacing_for(self, width: float) -> float:
        """The spacing a shape of `width` needs from the layer's routed copper (at least
        the layer's own spacing; more for wide shapes where a spacing table says so)."""
        if self.table is None:
            return self.spacing
        return max(self.spacing, self.table.spacing(width))


@dataclass(frozen=True)
class ViaTech:
    """The via joining layers `lower` and `lower + 1`."""

    pair: int  # = lower
    name: str
    gds: tuple[int, int]  # the cut layer
    bottom: Rect  # metal on layer `pair`, relative to the via centre
    cut: Rect
    top: Rect  # metal on layer `pair + 1`
    cut_spacing: float
    definition: ViaDef
    alt: int = 0  # 0: the pair's via; k > 0: its alternate shape k - 1 (`ViaDef.alternates`)
    alternates: tuple["ViaTech", ...] = ()  # on the pair's via (alt 0): its alternates, alt 1, 2, ...

    @property
    def lower(self) -> int:
        return self.pair

    @property
    def upper(self) -> int:
        return self.pair + 1

    def metal(self, layer: int) -> Rect:
        """The via's metal rectangle on `layer` (its lower or upper layer)."""
        if layer == self.pair:
            return self.bottom
        if layer == self.pair + 1:
            return self.top
        raise ValueError(f"via {self.name} has no metal on layer {layer}")


def centre_clearance(width: float, spacing: float) -> float:
    """How far a wire centreline of `width` stays from foreign copper it must be `spacing`
    from: the one place this formula is written."""
    return spacing + width / 2.0


def centre_to_centre(width: float, spacing: float) -> float:
    """How far apart two wire centrelines of `width` stay to be `spacing` apart."""
    return width + spacing


def wide_part(geoms: np.ndarray, w: float, tol: float) -> np.ndarray:
    """The part of each polygon that is at least `w` wide (less `tol` each side): where a
    rectangle with shorter side `w` fits inside it, found by an opening (shrunk by ``w / 2``,
    grown back, edges offset with whole mitres): what a spacing table calls a shape's width,
    read on a net's merged copper by the checkers and the router (`era_route.merged`). For a
    rectangle it is all of it or nothing; for an L of thin arms with a wide foot, the foot.
    Empty geometries where nothing is that wide.

    Whole mitres (up to `WIDE_MITRE`) in both steps, because that is the one corner rule that
    KLayout's `Region.sized` (mode 4) and Shapely's mitred buffer both draw the same way, so
    the two checking engines call the same copper wide (`drc._opening`). Their other corner
    rules cut an acute corner off at different depths: at an acute notch (a 45-degree wire
    leaving the side of a pin) KLayout's default kept a sliver of the notch's corner that
    grew back "wide" where Shapely's cut left nothing (ispd18_test1's net154)."""
    h = w / 2.0 - tol
    shrunk = shapely.buffer(geoms, -h, join_style="mitre", mitre_limit=WIDE_MITRE)
    grown = shapely.buffer(shrunk, h, join_style="mitre", mitre_limit=WIDE_MITRE)
    return shapely.intersection(grown, geoms)


#: um: the precision at which a net's copper is merged (`merge`)
MERGE_GRID = 1e-6


def merge(geoms) -> object:
    """The union of copper pieces with their coordinates snapped to MERGE_GRID: pieces that
    meet edge to edge (a wire's side at x + w/2 and a via pad's at x' - h, one coordinate
    computed two ways, 1e-15 um apart) merge into one, as the checkers and DRC decks see
    them in integer database units, instead of leaving a crack that splits the copper or
    cuts a wide part in two."""
    return shapely.union_all(geoms, grid_size=MERGE_GRID)


#: `wide_part`'s mitre limit: whole mitres at corners down to 11.5 degrees, as KLayout's
#: `Region.sized` mode 4 draws them (it caps a mitre at about 10 times the size)
WIDE_MITRE = 10.0


def rect_width(r: Rect) -> float:
    """Width of a rectangle in the sense of the spacing rules: its shorter side."""
    return min(r[2] - r[0], r[3] - r[1])


def shifted(r: Rect, x: float, y: float) -> Rect:
    return (r[0] + x, r[1] + y, r[2] + x, r[3] + y)


def line_ends(part, max_len: float, min_turn: float) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Edges (a, b) of polygon `part`, interior on their left, shorter than `max_len` and
    turning outward by at least `min_turn` degrees at both corners: its line ends, of any
    direction. (Simplified first: the union of shapes whose edges should be collinear
    leaves steps of 1e-15 um.)"""
    part = shapely.geometry.polygon.orient(part.simplify(1e-4), 1.0)
    out = []
    for ring in [part.exterior, *part.interiors]:
        pts = np.array(ring.coords)[:-1]
        n = len(pts)
        if n < 3:
            continue
        d = np.roll(pts, -1, axis=0) - pts  # edge i: pts[i] -> pts[i+1]
        length = np.hypot(d[:, 0], d[:, 1])
        dprev = np.roll(d, 1, axis=0)
        turn = np.degrees(np.arctan2(dprev[:, 0] * d[:, 1] - dprev[:, 1] * d[:, 0],
                                     (dprev * d).sum(axis=1)))  # the turn at the start of edge i
        for i in np.flatnonzero((length < max_len - 1e-9) & (length > 0)):
            if turn[i] >= min_turn and turn[(i + 1) % n] >= min_turn:
                out.append((tuple(pts[i]), tuple(pts[(i + 1) % n])))
    return out


def line_end_front(a: tuple[float, float], b: tuple[float, float], within: float, depth: float):
    """The polygon in front of line end a -> b (interior on its left, `line_ends`): the edge
    widened by `within` at each end and pushed out by `depth`."""
    (ax, ay), (bx, by) = a, b
    ln = float(np.hypot(bx - ax, by - ay))
    tx, ty = (bx - ax) / ln, (by - ay) / ln
    nx, ny = ty, -tx  # outward: the interior is on the left
    return shapely.Polygon([(ax - tx * within, ay - ty * within), (bx + tx * within, by + ty * within),
                            (bx + tx * within + nx * depth, by + ty * within + ny * depth),
                            (ax - tx * within + nx * depth, ay - ty * within + ny * depth)])


def eol_fronts(rect: Rect, rule: EndOfLine | None, shrink: float = 0.0) -> list[Rect]:
    """The end-of-line fronts of a copper rectangle: for each of its edges shorter than
    `rule.width` (a line end: both corners turn outward), the area in front of it that no
    foreign copper may overlap: the edge widened by `rule.within` on both sides and pushed
    out by `rule.spacing`. `shrink` takes that much off every side of each front, so that
    "at distance < clearance" tests on the shrunk front mean "overlaps by more than a
    tolerance" (era_route.raster). Left, right, bottom, top; [] without a rule.

    The fronts are those of the rectangle alone: where the net's own copper joins the edge
    it is no longer a line end, and a front there only repeats what the joining copper's
    own spacing keeps out."""
    if rule is None:
        return []
    x0, y0, x1, y1 = rect
    out = []
    if y1 - y0 < rule.width:  # the left and right edges are line ends
        out += [edge_front("left", x0, y0, y1, rule, shrink), edge_front("right", x1, y0, y1, rule, shrink)]
    if x1 - x0 < rule.width:  # the bottom and top edges
        out += [edge_front("bottom", y0, x0, x1, rule, shrink), edge_front("top", y1, x0, x1, rule, shrink)]
    return out


def edge_front(side: str, at: float, lo: float, hi: float, rule: EndOfLine, shrink: float = 0.0) -> Rect:
    """The end-of-line front of an axis-aligned line end facing `side` ("left", "right",
    "bottom", "top"): the edge at x = `at` (left/right) or y = `at` (bottom/top), from `lo`
    to `hi` along it; see `eol_fronts`."""
    s, t, e = rule.spacing, rule.within, shrink
    a, b = lo - t + e, hi + t - e
    if side == "left":
        return (at - s + e, a, at - e, b)
    if side == "right":
        return (at + e, a, at + s - e, b)
    if side == "bottom":
        return (a, at - s + e, b, at - e)
    if side == "top":
        return (a, at + e, b, at + s - e)
    raise ValueError(f"side {side!r}")


@dataclass(frozen=True)
class Tech:
    layers: tuple[LayerTech, ...]
    vias: tuple[ViaTech | None, ...]  # per adjacent pair (j, j+1); None: no via there
    via_cost: float

    @classmethod
    def of(cls, design: Design) -> "Tech":
        """The design's technology. Cached on the (frozen) design object."""
        got = design.__dict__.get("_tech")
        if got is None:
            got = _build(design)
            object.__setattr__(design, "_tech", got)
        return got

    # lookups ---------------------------------------------------------------------------
    def via(self, pair: int, alt: int = 0) -> ViaTech | None:
        """The via between layers `pair` and `pair + 1` (None where there is none), or its
        alternate shape `alt` (1, 2, ...; see `ViaDef.alternates`)."""
        v = self.vias[pair] if 0 <= pair < len(self.vias) else None
        return v if v is None or alt == 0 else v.alternates[alt - 1]

    def shapes(self, pair: int) -> tuple[ViaTech, ...]:
        """The pair's via and then its alternates, in the order to try them; () if none."""
        v = self.via(pair)
        return () if v is None else (v, *v.alternates)

    def vias_on(self, layer: int) -> list[tuple[int, ViaTech]]:
        """(pair, via) of each via with metal on `layer`: the pair below, then above."""
        return [(j, v) for j in (layer - 1, layer) if (v := self.via(j)) is not None]

    def width(self, layer: int) -> float:
        return self.layers[layer].width

    def spacing(self, layer: int, width: float = 0.0) -> float:
        """Spacing on `layer` between routed copper and a shape of `width`."""
        return self.layers[layer].spacing_for(width)

    # clearance formulas ----------------------------------------------------------------
    def clear_centre(self, layer: int, width: float = 0.0) -> float:
        """How far a wire centreline on `layer` stays from foreign copper of `width`."""
        return centre_clearance(self.layers[layer].width, self.spacing(layer, width))

    def centre_to_centre(self, layer: int) -> float:
        """How far apart two wire centrelines of different nets on `layer` stay."""
        ly = self.layers[layer]
        return centre_to_centre(ly.width, ly.spacing)


def check_vias(layers: Sequence[Layer], vias: Sequence[ViaDef]) -> None:
    """Raise `DesignError` ("vias: no via joins layers M2 and M3") unless every adjacent pair
    of layers has a via joining it (a single-layer design needs none)."""
    names = [layer.name for layer in layers]
    for lo, up in zip(names, names[1:]):
        if not any({v.lower, v.upper} == {lo, up} for v in vias):
            raise DesignError("vias", f"no via joins layers {lo} and {up}")


def _pair_vias(design: Design) -> list[ViaDef | None]:
    """The ViaDef joining layers i and i+1 for each i: matched by layer names, falling back
    to design.vias[i]; None where the design has none."""
    names = [layer.name for layer in design.layers]
    out: list[ViaDef | None] = []
    for i in range(len(names) - 1):
        found = next((v for v in design.vias if {v.lower, v.upper} == {names[i], names[i + 1]}), None)
        if found is None and i < len(design.vias):
            found = design.vias[i]
        out.append(found)
    return out


def _build(design: Design) -> Tech:
    r = design.rules
    pairs = _pair_vias(design)
    vias: list[ViaTech | None] = []
    for j, v in enumerate(pairs):
        if v is None:
            vias.append(None)
            continue
        flip = v.lower == design.layers[j + 1].name  # written upside down: metal follows the layers
        alts = []
        for k, a in enumerate(v.alternates):
            ab, at = (a.top, a.bottom) if flip else (a.bottom, a.top)
            alts.append(ViaTech(j, a.name, tuple(v.gds), ab, a.cut, at, float(v.cut_spacing), v, k + 1))
        bottom, cut, top = v.rects()
        if flip:
            bottom, top = top, bottom
        vias.append(ViaTech(j, v.name, tuple(v.gds), bottom, cut, top, float(v.cut_spacing), v, 0, tuple(alts)))
    layers = []
    for i, ly in enumerate(design.layers):
        w = float(r.wire_width if ly.width is None else ly.width)
        s = float(r.spacing if ly.spacing is None else ly.spacing)
        if ly.spacing_table is not None:
            widest = w
            for j in (i - 1, i):
                if 0 <= j < len(vias) and vias[j] is not None:
                    widest = max(widest, rect_width(vias[j].metal(i)))
            s = max(s, ly.spacing_table.spacing(widest))
        layers.append(LayerTech(i, ly.name, tuple(ly.gds), w, s, ly.directions, ly.direction,
                                ly.spacing_table, ly.min_area, ly.end_of_line, ly.wrong_way_cost))
    return Tech(tuple(layers), tuple(vias), float(r.via_cost))


