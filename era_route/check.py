"""Independent design-rule and connectivity checker for a routed design.

This module shares no code with the router: it reads the GDS file the router wrote back
with KLayout (or a routed DEF with KLayout's LEF/DEF reader), rebuilds the copper with
Shapely, and compares it with the `Design`. The rules it checks against are the design's
own, read through `era_route.tech` (per-layer width, spacing and spacing table; per-pair
via rectangles and cut spacing): the model, not the router.

GDS conventions (what the writer produces, and what another tool's GDS must follow; the
cell checked is the layout's single top cell or the one asked for, any dbu):

* for every design layer l with ``gds = (L, D)``:
  - ``(L, D)``: copper, GDS user property 1 = net name (on the shape, or on the instance of
    the cell it sits in). Routed wires are PATHS of at least the layer's width
    (``Tech.layers[l].width``): round-ended paths are checked exactly as spine and radius,
    any other end style as the path's exact polygon; boxes and polygons (the metal of vias,
    era-route's 45-degree wire pieces) are copper exactly as drawn. Text labels on this
    layer are ignored.
  - ``(L, D+1)``: pins (a point pin is a square of the layer's width; property 1 = net
    name). The checker takes pin copper from the design, not from these shapes; they are
    only checked for a net property.
  - ``(L, D+2)``: obstacles. Ignored here: obstacles come from ``design.obstacles``.
* a via of pair j (``Tech.via(j)``, joining layers j and j+1) at (x, y) is three boxes, each
  with property 1 = net name: its bottom metal (``ViaTech.bottom`` shifted to (x, y)) on
  layer j's ``(L, D)``, its top metal on layer j+1's ``(L, D)``, and its cut
  (``ViaTech.cut``) on the via's gds ``(VL, VD)``. The cut is what joins the two layers: it
  connects the copper of its net that it touches on each of them, and it must be enclosed
  by copper of its net on both.
* ``(0, 0)``: die outline, ignored.

Geometry is kept exact: a round-ended path is its spine (split into segments) plus a radius
``width / 2`` (i.e. ``LineString(spine).buffer(width / 2)`` with round caps and joins), so the
distance between two pieces of copper is ``distance(core_a, core_b) - r_a - r_b`` with no
polygon approximation. Point pins are a disc of the pin layer's width; rect pins, via metal,
boxes and obstacles are polygons (radius 0).

Rules checked (``tol`` = 0.001 um, the GDS grid), each with the rules of its own layer:

1. shorts: copper of two different nets touching or overlapping on one layer (or a cut
   landing on another net's copper);
2. spacing: copper of different nets, and copper and obstacles, on layer l at least
   ``spacing_l - tol`` apart, where ``spacing_l`` is the layer's spacing, or where the layer
   has a spacing table, ``max(layer spacing, table.spacing(width of the wider shape))``
   (the table's longest parallel-run column). The width of a shape is its shorter side
   for a rectangle and the wire's width for a wire; any other polygon's width is local:
   a table row for width w applies to the part of it where a rectangle w wide fits
   inside (`_wide_part`, an opening), not to all of it by its bounding box; and the same
   on each net's merged copper (`_merged_wide`: a wire beside its own pin is as wide as
   both). Pairs made only of design pins and obstacles are the design's business and are
   not reported;
3. width: wires no narrower than their layer's width, boxes and polygons nowhere narrower;
4. enclosure: every via cut covered by copper of its net on both of its layers;
5. cut spacing: cuts of different vias on one cut layer at least ``ViaTech.cut_spacing -
   tol`` apart (where that is > 0), whatever their nets;
6. opens: all pins of a net in one connected component of its copper (touching within a
   layer; a cut joins its two layers);
7. off-die: every routed shape (its real, round-capped extent) inside ``design.die``, except
   that a wire or via may end in its own net's pin where that pin lies across the die edge
   (its spine or centre, where off the die, inside the pin).

`era_route.rdb.write_rdb` writes a report as a KLayout report database; docs/checking.md lists
the rules checked and not checked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, NamedTuple, Sequence

import re

import klayout.db as db
import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry

from .errors import CheckError
from .model import Design
from .tech import Tech, ViaTech, line_end_front, line_ends, wide_part

TOL = 0.001  # um: GDS database unit; spacing may be short by this much
TOUCH = 1e-6  # um: copper closer than this touches (connects, or shorts)
_SPNET = ".SPNET"  # layer-name suffix of the special wiring read from a DEF


# --------------------------------------------------------------------------- report


class Short(NamedTuple):
    net_a: str
    net_b: str
    layer: str
    location: tuple[float, float]


class Spacing(NamedTuple):
    what_a: str  # a net name
    what_b: str  # a net name, or "<obstacle PATH>"
    layer: str
    distance: float
    required: float


class Open(NamedTuple):
    net: str
    detail: str
    boxes: tuple = ()  # bounding box (um) of each unconnected group of pins, largest group first


class OffDie(NamedTuple):
    net: str
    layer: str
    bbox: tuple[float, float, float, float]  # real extent of the copper, um


class Unknown(NamedTuple):
    layer: str  # layer name (or "L/D")
    kind: str  # "wire", "via", "pin", "box", "polygon"
    bbox: tuple[float, float, float, float]


class Width(NamedTuple):
    net: str
    layer: str
    width: float  # um, the narrowest found
    required: float
    location: tuple[float, float]


class Enclosure(NamedTuple):
    """A via cut not covered by copper of its net on one of its two metal layers."""

    net: str
    via: str  # the via's name
    layer: str  # the metal layer lacking the enclosure
    location: tuple[float, float]  # centre of the cut


class CutSpacing(NamedTuple):
    net_a: str
    net_b: str  # may be net_a: two vias of one net too close
    via: str  # the via (cut layer) name
    distance: float
    required: float
    location: tuple[float, float]


class MinArea(NamedTuple):
    """A piece of merged copper of one net on one layer smaller than the layer's AREA."""

    net: str
    layer: str
    area: float  # um^2
    required: float
    location: tuple[float, float]  # a point of the piece


class EndOfLine(NamedTuple):
    """Foreign copper (or an obstacle) in front of a line end closer than the EOL spacing."""

    net: str  # the net whose line end it is
    other: str  # a net name, or "<obstacle PATH>"
    layer: str
    distance: float  # um, from the line-end edge
    required: float
    location: tuple[float, float]  # the middle of the line-end edge


class Malformed(NamedTuple):
    what: str
    detail: str


_KINDS = ("shorts", "spacing", "opens", "off_die", "width", "enclosure", "cut_spacing",
          "min_area", "end_of_line", "unknown", "malformed")
KINDS = _KINDS  # the violation kinds, in report order


@dataclass
class CheckReport:
    shorts: list[Short] = field(default_factory=list)
    spacing: list[Spacing] = field(default_factory=list)  # one per (a, b, layer), the worst
    spacing_locations: list[tuple[float, float]] = field(default_factory=list)  # parallel
    opens: list[Open] = field(default_factory=list)
    off_die: list[OffDie] = field(default_factory=list)
    width: list[Width] = field(default_factory=list)  # copper narrower than its layer's width
    enclosure: list[Enclosure] = field(default_factory=list)  # one per (cut, metal layer)
    cut_spacing: list[CutSpacing] = field(default_factory=list)  # one per (a, b, via), the worst
    min_area: list[MinArea] = field(default_factory=list)  # one per piece below the layer's AREA
    end_of_line: list[EndOfLine] = field(default_factory=list)  # one per (net, other, layer), the worst
    unknown: list[Unknown] = field(default_factory=list)  # shapes without a net property
    malformed: list[Malformed] = field(default_factory=list)  # breaks the GDS conventions
    notes: list[str] = field(default_factory=list)  # informational; do not affect `ok`
    stats: dict[str, int] = field(default_factory=dict)
    cell: str = ""  # the layout's cell that was checked (the DEF's DESIGN)

    @property
    def ok(self) -> bool:
        return not any(getattr(self, k) for k in _KINDS)

    def per_net(self) -> dict[str, int]:
        """Violations per net name (a short or spacing violation counts for both nets)."""
        out: dict[str, int] = {}

        def add(name: str) -> None:
            if not name.startswith("<obstacle"):
                out[name] = out.get(name, 0) + 1

        for v in self.shorts:
            add(v.net_a)
            add(v.net_b)
        for v in self.spacing:
            add(v.what_a)
            add(v.what_b)
        for v in self.cut_spacing:
            add(v.net_a)
            if v.net_b != v.net_a:
                add(v.net_b)
        for rows in (self.opens, self.off_die, self.width, self.enclosure, self.min_area):
            for v in rows:
                add(v.net)
        for v in self.end_of_line:
            add(v.net)
            add(v.other)
        return out

    def violations(self) -> list[tuple[str, str, list[tuple[float, float, float, float]], list[str]]]:
        """Every violation as (kind, one-line text, marker boxes in um, net names), kinds in
        `KINDS` order: what the `.lyrdb` report database holds, one item each."""
        out: list[tuple[str, str, list[tuple[float, float, float, float]], list[str]]] = []

        def at(p: tuple[float, float], r: float = 0.05) -> list[tuple[float, float, float, float]]:
            return [(p[0] - r, p[1] - r, p[0] + r, p[1] + r)]

        for s in self.shorts:
            out.append(("shorts", f"short {s.net_a} / {s.net_b} on {s.layer} at {_fmt_pt(s.location)}",
                        at(s.location), [s.net_a, s.net_b]))
        locs = list(self.spacing_locations) + [None] * len(self.spacing)
        for v, loc in zip(self.spacing, locs):
            nets = [v.what_a] + ([] if v.what_b.startswith("<obstacle") else [v.what_b])
            out.append(("spacing", f"spacing {v.what_a} / {v.what_b} on {v.layer}: {v.distance:.4f} um < "
                        f"{v.required:g} um", at(loc, max(v.required / 2, 0.05)) if loc is not None else [],
                        nets))
        for o in self.opens:
            out.append(("opens", f"open {o.net}: {o.detail}", list(o.boxes), [o.net]))
        for o in self.off_die:
            out.append(("off_die", f"off-die {o.net} on {o.layer}, extent {_fmt_box(o.bbox)}", [o.bbox], [o.net]))
        for v in self.width:
            out.append(("width", f"width {v.net} on {v.layer}: {v.width:.4f} um < {v.required:g} um",
                        at(v.location, max(v.required / 2, 0.05)), [v.net]))
        for v in self.enclosure:
            out.append(("enclosure", f"via {v.via} of {v.net}: cut not covered by its copper on {v.layer}",
                        at(v.location), [v.net]))
        for v in self.cut_spacing:
            out.append(("cut_spacing", f"cut spacing {v.net_a} / {v.net_b} ({v.via}): {v.distance:.4f} um < "
                        f"{v.required:g} um", at(v.location, max(v.required / 2, 0.05)),
                        sorted({v.net_a, v.net_b})))
        for v in self.min_area:
            out.append(("min_area", f"min-area {v.net} on {v.layer}: {v.area:.4f} um^2 < {v.required:g} um^2",
                        at(v.location), [v.net]))
        for v in self.end_of_line:
            nets = [v.net] + ([] if v.other.startswith("<obstacle") else [v.other])
            out.append(("end_of_line", f"end-of-line {v.net} / {v.other} on {v.layer}: {v.distance:.4f} um < "
                        f"{v.required:g} um in front of the line end", at(v.location, max(v.required / 2, 0.05)),
                        nets))
        for u in self.unknown:
            out.append(("unknown", f"{u.kind} on {u.layer} without a net property", [u.bbox], []))
        for m in self.malformed:
            out.append(("malformed", f"{m.what}: {m.detail}", [], []))
        return out

    def summary(self, limit: int = 10) -> str:
        head = "check: OK" if self.ok else "check: FAILED"
        counts = ", ".join(f"{len(getattr(self, k))} {k.replace('_', '-')}" for k in _KINDS)
        lines = [f"{head} ({counts})"]
        if self.stats:
            lines.append("  checked: " + ", ".join(f"{v} {k}" for k, v in self.stats.items()))
        per_net = self.per_net()
        if per_net:
            worst = sorted(per_net.items(), key=lambda kv: (-kv[1], kv[0]))
            shown = ", ".join(f"{n} ({c})" for n, c in worst[:limit])
            more = f", ... and {len(worst) - limit} more" if len(worst) > limit else ""
            lines.append(f"  nets with violations: {len(per_net)}: {shown}{more}")

        def section(title: str, rows: list[str]) -> None:
            if not rows:
                return
            lines.append(f"  {title}:")
            lines.extend(f"    {r}" for r in rows[:limit])
            if len(rows) > limit:
                lines.append(f"    ... and {len(rows) - limit} more")

        section(
            "shorts",
            [f"{s.net_a} / {s.net_b} on {s.layer} at {_fmt_pt(s.location)}" for s in self.shorts],
        )
        section(
            "spacing",
            [
                f"{v.what_a} / {v.what_b} on {v.layer}: {v.distance:.4f} um < {v.required:g} um"
                + (f" at {_fmt_pt(loc)}" if loc is not None else "")
                for v, loc in zip(
                    self.spacing,
                    list(self.spacing_locations) + [None] * len(self.spacing),  # type: ignore
                )
            ],
        )
        section("opens", [f"{o.net}: {o.detail}" for o in self.opens])
        section(
            "off-die",
            [f"{o.net} on {o.layer}, extent {_fmt_box(o.bbox)}" for o in self.off_die],
        )
        section(
            "width",
            [f"{v.net} on {v.layer}: {v.width:.4f} um < {v.required:g} um at {_fmt_pt(v.location)}"
             for v in self.width],
        )
        section(
            "enclosure",
            [f"via {v.via} of {v.net} at {_fmt_pt(v.location)}: cut not covered by {v.net}'s "
             f"copper on {v.layer}" for v in self.enclosure],
        )
        section(
            "cut spacing",
            [f"{v.net_a} / {v.net_b} cuts of {v.via}: {v.distance:.4f} um < {v.required:g} um at "
             f"{_fmt_pt(v.location)}" for v in self.cut_spacing],
        )
        section("min-area", [f"{v.net} on {v.layer}: {v.area:.4f} um^2 < {v.required:g} um^2 at "
                             f"{_fmt_pt(v.location)}" for v in self.min_area])
        section("end-of-line", [f"{v.net} / {v.other} on {v.layer}: {v.distance:.4f} um < {v.required:g} um "
                                f"in front of the line end at {_fmt_pt(v.location)}" for v in self.end_of_line])
        section(
            "without net property",
            [f"{u.kind} on {u.layer}, extent {_fmt_box(u.bbox)}" for u in self.unknown],
        )
        section("malformed", [f"{m.what}: {m.detail}" for m in self.malformed])
        section("notes", list(self.notes))
        return "\n".join(lines)


def _fmt_pt(p: tuple[float, float]) -> str:
    return f"({p[0]:.3f}, {p[1]:.3f})"


def _fmt_box(b: tuple[float, float, float, float]) -> str:
    return f"({b[0]:.3f}, {b[1]:.3f})-({b[2]:.3f}, {b[3]:.3f})"


# --------------------------------------------------------------------------- the rules


class _Rules:
    """The design's rules as the checker applies them (read from `era_route.tech`)."""

    def __init__(self, design: Design) -> None:
        self.tech = Tech.of(design)
        self.width = [ly.width for ly in self.tech.layers]
        # the layer's own minimum spacing (the resolved `LayerTech.spacing` is the router's
        # rule among its widest copper; the check applies the table by the shapes' widths)
        self.base = [float(design.rules.spacing if ly.spacing is None else ly.spacing)
                     for ly in design.layers]
        self.table = [lt.table for lt in self.tech.layers]
        self.max_spacing = []
        for s, t in zip(self.base, self.table):
            self.max_spacing.append(max([s] + ([v for row in t.spacings for v in row] if t else [])))

    def spacing(self, layer: int, wider: np.ndarray) -> np.ndarray:
        """Required spacing on `layer` between shapes whose wider one has width `wider`."""
        s = self.base[layer]
        t = self.table[layer]
        if t is None:
            return np.full(len(wider), s)
        uniq, inv = np.unique(np.round(wider, 9), return_inverse=True)
        vals = np.array([max(s, t.spacing(float(w))) for w in uniq])
        return vals[inv]


def _geom_width(geom: BaseGeometry) -> float:
    """The shorter side of the bounding box: a rectangle's width in the sense of the spacing
    rules (any other polygon's width is local: `_wide_part`)."""
    x0, y0, x1, y1 = geom.bounds
    return float(min(x1 - x0, y1 - y0))


def _wide_part(geoms: np.ndarray, w: float) -> np.ndarray:
    """`tech.wide_part` at the checker's tolerance."""
    return wide_part(geoms, w, TOL)


# --------------------------------------------------------------------------- copper items

_PIN, _WIRE, _VIA, _OBST, _OTHER = "pin", "wire", "via", "obstacle", "copper"


class _Items:
    """Flat columns of copper/obstacle pieces: core geometry + radius, per layer; and the
    via cuts, per adjacent layer pair."""

    def __init__(self, design: Design) -> None:
        self.design = design
        self.rules = _Rules(design)
        self.tech = self.rules.tech
        self.layer_names = [layer.name for layer in design.layers]
        self.layer_ix = {n: i for i, n in enumerate(self.layer_names)}
        self.net_names: list[str] = [net.name for net in design.nets]
        self.net_ix: dict[str, int] = {n: i for i, n in enumerate(self.net_names)}
        self.core: list[BaseGeometry] = []
        self.radius: list[float] = []
        self.width: list[float] = []  # width of the shape the piece belongs to (spacing tables)
        # a polygon other than a rectangle: its width is local (`_wide_part`), width[i] is 0
        self.local: list[bool] = []
        self.layer: list[int] = []
        self.net: list[int] = []  # -1 for obstacles
        self.kind: list[str] = []
        self.group: list[int] = []  # connectivity node (a path, a via, a pin, ...)
        self.label: list[str] = []  # obstacle label
        # where the piece is attached (wire spine, via centre); None: the piece itself. A piece
        # off the die is excused when its anchor's off-die part lies in its net's own pin there
        self.anchor: list[BaseGeometry | None] = []
        self.n_groups = 0
        self.pin_groups: dict[int, list[tuple[int, str]]] = {}  # net -> [(group, desc)]
        self.routed_nets: set[int] = set()
        # cuts: geometry, net, pair (lower layer), connectivity group, via instance
        self.cut_geom: list[BaseGeometry] = []
        self.cut_net: list[int] = []
        self.cut_pair: list[int] = []
        self.cut_group: list[int] = []
        self.cut_via: list[int] = []  # cuts of one via instance (a DEF via array) share it
        self.n_vias = 0
        # boxes whose Shapely geometry is made in one go by `flush` (index, bounds)
        self._boxes: list[tuple[int, tuple[float, float, float, float]]] = []
        self._cut_boxes: list[tuple[int, tuple[float, float, float, float]]] = []

    def net_id(self, name: str) -> int:
        i = self.net_ix.get(name)
        if i is None:
            i = len(self.net_names)
            self.net_names.append(name)
            self.net_ix[name] = i
        return i

    def new_group(self) -> int:
        self.n_groups += 1
        return self.n_groups - 1

    def new_via(self) -> int:
        self.n_vias += 1
        return self.n_vias - 1

    def add(
        self,
        net: int,
        layer: int,
        core: BaseGeometry,
        radius: float,
        kind: str,
        group: int,
        label: str = "",
        width: float | None = None,
        anchor: BaseGeometry | None = None,
    ) -> None:
        self.core.append(core)
        self.anchor.append(anchor)
        self.radius.append(radius)
        local = width is None and radius <= 0 and isinstance(core, Polygon) and not _is_rect(core)
        self.local.append(local)
        self.width.append(float(width) if width is not None
                          else (2.0 * radius if radius > 0 else 0.0 if local else _geom_width(core)))
        self.layer.append(layer)
        self.net.append(net)
        self.kind.append(kind)
        self.group.append(group)
        self.label.append(label)
        if kind in (_WIRE, _VIA, _OTHER):
            self.routed_nets.add(net)

    def add_box(self, net: int, layer: int, bounds, kind: str, group: int | None = None,
                anchor: BaseGeometry | None = None) -> int:
        """A rectangle (x0, y0, x1, y1); its geometry is made by `flush`."""
        g = self.new_group() if group is None else group
        self._boxes.append((len(self.core), tuple(bounds)))
        self.add(net, layer, None, 0.0, kind, g,  # type: ignore[arg-type]
                 width=min(bounds[2] - bounds[0], bounds[3] - bounds[1]), anchor=anchor)
        return g

    def add_cut_box(self, net: int, pair: int, bounds, via: int | None = None) -> int:
        self._cut_boxes.append((len(self.cut_geom), tuple(bounds)))
        return self.add_cut(net, pair, None, via)  # type: ignore[arg-type]

    def flush(self) -> None:
        """Make the geometry of the boxes added since the last call."""
        for pending, out in ((self._boxes, self.core), (self._cut_boxes, self.cut_geom)):
            if pending:
                b = np.array([bb for _, bb in pending], dtype=float)
                for (i, _), g in zip(pending, shapely.box(b[:, 0], b[:, 1], b[:, 2], b[:, 3])):
                    out[i] = g
                pending.clear()

    def add_cut(self, net: int, pair: int, geom: BaseGeometry, via: int | None = None) -> int:
        g = self.new_group()
        self.cut_geom.append(geom)
        self.cut_net.append(net)
        self.cut_pair.append(pair)
        self.cut_group.append(g)
        self.cut_via.append(self.new_via() if via is None else via)
        self.routed_nets.add(net)
        return g

    def add_spine(self, net: int, layer: int, pts: Sequence[tuple[float, float]], r: float,
                  kind: str = _WIRE, group: int | None = None) -> int:
        """A round-ended, round-joined wire: one item per segment, all in one group."""
        g = self.new_group() if group is None else group
        pts = [tuple(map(float, p)) for p in pts]
        dedup = [pts[0]] if pts else []
        for p in pts[1:]:
            if p != dedup[-1]:
                dedup.append(p)
        if len(dedup) == 1:
            self.add(net, layer, Point(dedup[0]), r, kind, g)
        for a, b in zip(dedup, dedup[1:]):
            self.add(net, layer, LineString([a, b]), r, kind, g)
        return g

    def add_geometry(self, net: int, layer: int, geom: BaseGeometry, kind: str,
                     group: int | None = None, width: float | None = None) -> list[int]:
        """Polygons as they are; lines and points as wire spines of the layer's width."""
        r = self.rules.width[layer] / 2.0
        groups = []
        for part in shapely.get_parts(geom):
            if part.is_empty:
                continue
            g = self.new_group() if group is None else group
            groups.append(g)
            if isinstance(part, Polygon):
                self.add(net, layer, part, 0.0, kind, g, width=width)
            elif isinstance(part, LineString):
                self.add_spine(net, layer, list(part.coords), r, kind, g)
            elif isinstance(part, Point):
                self.add(net, layer, part, r, kind, g)
            else:  # LinearRing etc.
                self.add(net, layer, part, 0.0, kind, g, width=width)
        return groups

    def add_via(self, net: int, pair: int, x: float, y: float) -> None:
        """A whole via of `pair` centred at (x, y): its two metal rectangles and its cut."""
        v = self.tech.via(pair)
        assert v is not None
        self.add_box(net, v.lower, _shifted(v.bottom, x, y), _VIA, anchor=Point(x, y))
        self.add_box(net, v.upper, _shifted(v.top, x, y), _VIA, anchor=Point(x, y))
        self.add_cut_box(net, pair, _shifted(v.cut, x, y))

    def add_design(self) -> None:
        """Pins (as copper of their net) and obstacles from the design."""
        d = self.design
        for net in d.nets:
            ni = self.net_id(net.name)
            plist = self.pin_groups.setdefault(ni, [])
            for k, pin in enumerate(net.pins):
                li = self.layer_ix.get(pin.layer)
                desc = pin.path or f"{net.name}.pins[{k}]"
                if li is None:
                    plist.append((-1, desc))
                    continue
                g = self.new_group()
                if pin.shapes:  # a pin of several shapes (LEF ports): one piece of copper
                    for sl, sr in pin.shapes:
                        if sl in self.layer_ix:
                            self.add_box(ni, self.layer_ix[sl], sr, _PIN, g)
                elif pin.rect is not None:
                    self.add_box(ni, li, pin.rect, _PIN, g)
                else:
                    self.add(ni, li, Point(pin.at), self.rules.width[li] / 2.0, _PIN, g)
                plist.append((g, desc))
        for k, ob in enumerate(d.obstacles):
            label = f"<obstacle {ob.path or f'obstacles[{k}]'}>"
            layers = range(len(d.layers)) if ob.layer is None else [self.layer_ix.get(ob.layer)]
            for li in layers:
                if li is None:
                    continue
                for part in shapely.get_parts(ob.polygon):
                    self.add(-1, li, part, 0.0, _OBST, -1, label)


def _shifted(r, x: float, y: float) -> tuple[float, float, float, float]:
    return (r[0] + x, r[1] + y, r[2] + x, r[3] + y)


# --------------------------------------------------------------------------- the check


class _UnionFind:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, a: int) -> int:
        p = self.parent
        while p[a] != a:
            p[a] = p[p[a]]
            a = p[a]
        return a

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[rb] = ra


def _check_items(items: _Items, report: CheckReport, failed_nets: Iterable[str]) -> CheckReport:
    items.flush()
    d = items.design
    rules = items.rules
    x0, y0, x1, y1 = d.die
    uf = _UnionFind(items.n_groups)
    failed = set(failed_nets)

    core = np.array(items.core, dtype=object)
    radius = np.array(items.radius, dtype=float)
    width = np.array(items.width, dtype=float)
    local = np.array(items.local, dtype=bool)
    layer = np.array(items.layer, dtype=int)
    net = np.array(items.net, dtype=int)
    kind = np.array(items.kind, dtype=object)
    group = np.array(items.group, dtype=int)
    routed = np.isin(kind, [_WIRE, _VIA, _OTHER])
    is_obst = kind == _OBST
    is_pin = kind == _PIN

    # (7) off-die: a convex die contains a piece iff it contains its real bounding box.
    if len(core):
        bounds = shapely.bounds(core)
        ext = bounds + np.stack([-radius, -radius, radius, radius], axis=1)
        beyond = ((ext[:, 0] < x0 - TOL) | (ext[:, 1] < y0 - TOL)
                  | (ext[:, 2] > x1 + TOL) | (ext[:, 3] > y1 + TOL))
        out = routed & beyond
        # a pin placed across the die edge (an IO pin on the boundary): its own net's wires
        # and vias may end in it, and their copper there is not off the die
        edge_pins: dict[int, list[BaseGeometry]] = {}
        for i in np.flatnonzero(is_pin & beyond):
            edge_pins.setdefault(int(net[i]), []).append(
                core[i] if radius[i] <= 0 else core[i].buffer(radius[i], quad_segs=16))
        edge_union = {n: shapely.union_all(g).buffer(TOL) for n, g in edge_pins.items()}
        inner = shapely.box(x0 + TOL, y0 + TOL, x1 - TOL, y1 - TOL)
        seen_off: dict[tuple[int, int, int], int] = {}
        for i in np.flatnonzero(out):
            pin = edge_union.get(int(net[i]))
            if pin is not None:
                a = items.anchor[i] if items.anchor[i] is not None else core[i]
                if pin.covers(a.difference(inner)):
                    continue
            key = (int(net[i]), int(layer[i]), int(group[i]))
            bb = tuple(float(v) for v in ext[i])
            if key in seen_off:  # merge segments of one wire
                j = seen_off[key]
                o = report.off_die[j]
                report.off_die[j] = o._replace(bbox=(
                    min(o.bbox[0], bb[0]), min(o.bbox[1], bb[1]),
                    max(o.bbox[2], bb[2]), max(o.bbox[3], bb[3]),
                ))
                continue
            seen_off[key] = len(report.off_die)
            report.off_die.append(
                OffDie(items.net_names[net[i]], items.layer_names[layer[i]], bb)  # type: ignore
            )

    shorts: dict[tuple[str, str, str], Short] = {}
    viol: dict[tuple[str, str, str], tuple[Spacing, tuple[float, float]]] = {}
    trees: dict[int, tuple[np.ndarray, shapely.STRtree]] = {}

    # (1, 2) shorts and spacing, layer by layer with the layer's own rules
    for li, lname in enumerate(items.layer_names):
        idx = np.flatnonzero(layer == li)
        if not len(idx):
            continue
        cores = core[idx]
        rad = radius[idx]
        tree = shapely.STRtree(cores)
        trees[li] = (idx, tree)
        if len(idx) < 2:
            continue
        reach = max(rules.max_spacing[li] - TOL, TOUCH)
        qi, qj = tree.query(cores, predicate="dwithin", distance=reach + rad + rad.max())
        keep = qi < qj
        a, b = idx[qi[keep]], idx[qj[keep]]
        if not len(a):
            continue
        dist = shapely.distance(core[a], core[b]) - radius[a] - radius[b]
        same = (net[a] == net[b]) & (net[a] >= 0)
        # connectivity within the layer
        for i, j in zip(a[same & (dist <= TOUCH)], b[same & (dist <= TOUCH)]):
            uf.union(int(group[i]), int(group[j]))
        # pairs that matter for shorts/spacing: different owners, at least one routed piece
        diff = ~same & ~(is_obst[a] & is_obst[b])
        cand = diff & (routed[a] | routed[b]) & (dist < max(reach, 2 * TOUCH))
        a, b, dist = a[cand], b[cand], dist[cand]
        required = rules.spacing(li, np.maximum(width[a], width[b]))
        near = [None] * len(a)  # where a spacing-table row measured the pair (its wide part)
        if rules.table[li] is not None and local[idx].any():
            dist, required, near = _wide_rows(items, rules, li, a, b, dist, required, core, radius, width, local)
        relevant = (dist < required - TOL) | (dist <= TOUCH)
        for i, j, dd, req, at in zip(a[relevant], b[relevant], dist[relevant], required[relevant],
                                     [near[k] for k in np.flatnonzero(relevant)]):
            i, j = int(i), int(j)
            if is_obst[i]:
                i, j = j, i  # copper first
            ca = items.net_names[net[i]]
            if is_obst[j]:
                cb = items.label[j]
            else:
                cb = items.net_names[net[j]]
                if cb < ca:
                    ca, cb = cb, ca
            loc = _location(core[i], core[j]) if at is None else at
            if not is_obst[j] and dd <= TOUCH:
                shorts.setdefault((ca, cb, lname), Short(ca, cb, lname, loc))
                continue
            key = (ca, cb, lname)
            dd = max(float(dd), 0.0)
            old = viol.get(key)
            if old is None or dd - float(req) < old[0].distance - old[0].required:
                viol[key] = (Spacing(ca, cb, lname, dd, float(req)), loc)

    # (4, 5) cuts: they join their two layers, need their net's metal on both, keep apart
    if items.cut_geom:
        _check_cuts(items, report, uf, trees, shorts, core, radius, net, is_obst)

    if any(lt.min_area or lt.end_of_line or lt.table for lt in items.tech.layers):
        wide_viol = _check_area_eol(items, report, core, radius, layer, net, routed, is_obst, trees)
        for key, v, loc in wide_viol:  # spacing-table rows on merged copper: the worst per pair
            old = viol.get(key)
            if old is None or v.distance - v.required < old[0].distance - old[0].required:
                viol[key] = (v, loc)
        shorted = {frozenset((s.net_a, s.net_b)) for s in shorts.values()}
        report.end_of_line[:] = [v for v in report.end_of_line if frozenset((v.net, v.other)) not in shorted]

    report.shorts.extend(shorts.values())
    for key, (v, loc) in viol.items():
        if key in shorts:  # the short already says it
            continue
        report.spacing.append(v)
        report.spacing_locations.append(loc)

    # (6) opens
    bbox_of: dict[int, tuple[float, float, float, float]] = {}  # pin group -> its extent
    for i in np.flatnonzero(is_pin):
        b = tuple(float(v) for v in ext[i])
        o = bbox_of.get(int(group[i]))
        bbox_of[int(group[i])] = b if o is None else (min(o[0], b[0]), min(o[1], b[1]),
                                                      max(o[2], b[2]), max(o[3], b[3]))
    for ni, pins in items.pin_groups.items():
        name = items.net_names[ni]
        if name in failed or len(pins) < 2:
            continue
        bad = [desc for g, desc in pins if g < 0]
        if bad:
            report.opens.append(Open(name, f"pin(s) on a layer not in the design: {bad}"))
            continue
        comps: dict[int, list[str]] = {}
        for g, desc in pins:
            comps.setdefault(uf.find(g), []).append(desc)
        if len(comps) > 1:
            parts = sorted(comps.values(), key=len, reverse=True)
            routed_here = ni in items.routed_nets
            detail = "no routed copper; " if not routed_here else ""
            detail += f"pins in {len(parts)} unconnected groups: " + "; ".join(
                "[" + ", ".join(p) + "]" for p in parts
            )
            boxes = []
            for part in parts:
                bb = [bbox_of.get(g) for g, desc in pins if desc in part]
                bb = [b for b in bb if b is not None]
                if bb:
                    boxes.append((min(b[0] for b in bb), min(b[1] for b in bb),
                                  max(b[2] for b in bb), max(b[3] for b in bb)))
            report.opens.append(Open(name, detail, tuple(boxes)))

    report.stats.update(
        nets=len(d.nets),
        pieces=int(routed.sum()),
        pins=int(is_pin.sum()),
        obstacle_pieces=int(is_obst.sum()),
    )
    if items.cut_geom:
        report.stats["cuts"] = len(items.cut_geom)
    return report


def _check_cuts(items: _Items, report: CheckReport, uf: _UnionFind, trees, shorts,
                core, radius, net, is_obst) -> None:
    tech = items.tech
    cgeom = np.array(items.cut_geom, dtype=object)
    cnet = np.array(items.cut_net, dtype=int)
    cpair = np.array(items.cut_pair, dtype=int)
    cgroup = np.array(items.cut_group, dtype=int)
    cvia = np.array(items.cut_via, dtype=int)
    cb = shapely.bounds(cgeom)
    # the cut less the tolerance: metal may fall short of the cut's edge by `tol`
    shrunk = shapely.box(np.minimum(cb[:, 0] + TOL, (cb[:, 0] + cb[:, 2]) / 2),
                         np.minimum(cb[:, 1] + TOL, (cb[:, 1] + cb[:, 3]) / 2),
                         np.maximum(cb[:, 2] - TOL, (cb[:, 0] + cb[:, 2]) / 2),
                         np.maximum(cb[:, 3] - TOL, (cb[:, 1] + cb[:, 3]) / 2))
    sb = shapely.bounds(shrunk)
    corners = [shapely.points(sb[:, i], sb[:, j]) for i, j in ((0, 1), (2, 1), (0, 3), (2, 3))]
    centre = np.stack([(cb[:, 0] + cb[:, 2]) / 2, (cb[:, 1] + cb[:, 3]) / 2], axis=1)

    def via_name(c: int) -> str:
        v = tech.via(int(cpair[c]))
        return v.name if v is not None else f"pair {int(cpair[c])}"

    for side in (0, 1):  # the lower, then the upper layer of each cut
        lay = cpair + side
        for li in np.unique(lay):
            li = int(li)
            cs = np.flatnonzero(lay == li)
            lname = items.layer_names[li] if 0 <= li < len(items.layer_names) else str(li)
            covered = np.zeros(len(cs), dtype=bool)
            if li in trees:
                idx, tree = trees[li]
                rmax = float(radius[idx].max()) if len(idx) else 0.0
                qc, qi = tree.query(cgeom[cs], predicate="dwithin", distance=rmax + TOUCH)
                k = idx[qi]
                c = cs[qc]
                keep = ~is_obst[k]
                k, c, qc = k[keep], c[keep], qc[keep]
                dist = shapely.distance(core[k], cgeom[c]) - radius[k]
                same = (net[k] == cnet[c]) & (dist <= TOUCH)
                for kk, cc in zip(k[same], c[same]):
                    uf.union(int(cgroup[cc]), int(items.group[kk]))
                # another net's copper reaching into the cut: the cut joins them
                inside = ~same & (net[k] >= 0) & (shapely.distance(core[k], shrunk[c]) - radius[k] <= 0)
                for kk, cc in zip(k[inside], c[inside]):
                    na, nb = items.net_names[cnet[cc]], items.net_names[net[kk]]
                    if nb < na:
                        na, nb = nb, na
                    shorts.setdefault((na, nb, lname), Short(na, nb, lname, tuple(map(float, centre[cc]))))
                # enclosure: one piece covering the cut alone (capsules and discs are convex:
                # they cover a rectangle iff they hold its four corners), else the union
                ks, cc_, qs = k[same], c[same], qc[same]
                one = np.zeros(len(ks), dtype=bool)
                if len(ks):
                    r = radius[ks]
                    poly = r <= 0
                    if poly.any():
                        one[poly] = shapely.covers(core[ks[poly]], shrunk[cc_[poly]])
                    if (~poly).any():
                        far = np.max([shapely.distance(core[ks[~poly]], cn[cc_[~poly]]) for cn in corners],
                                     axis=0)
                        one[~poly] = far <= r[~poly] + 1e-9
                    covered[qs[one]] = True
                    for q in np.unique(qs[~covered[qs]]):
                        parts = [core[kk] if radius[kk] <= 0 else core[kk].buffer(radius[kk], quad_segs=64)
                                 for kk in ks[qs == q]]
                        if shapely.union_all(parts).covers(shrunk[cs[q]]):
                            covered[q] = True
            for q in np.flatnonzero(~covered):
                cc = int(cs[q])
                report.enclosure.append(Enclosure(items.net_names[cnet[cc]], via_name(cc), lname,
                                                  (round(float(centre[cc, 0]), 6), round(float(centre[cc, 1]), 6))))

    # cut spacing, per cut layer
    worst: dict[tuple[str, str, str], CutSpacing] = {}
    for pair in np.unique(cpair):
        v = tech.via(int(pair))
        need = v.cut_spacing if v is not None else 0.0
        if need <= 0:
            continue
        cs = np.flatnonzero(cpair == pair)
        if len(cs) < 2:
            continue
        tree = shapely.STRtree(cgeom[cs])
        qi, qj = tree.query(cgeom[cs], predicate="dwithin", distance=need)
        keep = qi < qj
        a, b = cs[qi[keep]], cs[qj[keep]]
        a, b = a[cvia[a] != cvia[b]], b[cvia[a] != cvia[b]]
        dist = shapely.distance(cgeom[a], cgeom[b])
        # two overlapping cuts of one net are one (oversized) cut, not two vias
        bad = (dist < need - TOL) & ~((cnet[a] == cnet[b]) & (dist <= TOUCH))
        for i, j, dd in zip(a[bad], b[bad], dist[bad]):
            na, nb = items.net_names[cnet[i]], items.net_names[cnet[j]]
            if nb < na:
                na, nb = nb, na
            key = (na, nb, v.name)
            if key not in worst or dd < worst[key].distance:
                worst[key] = CutSpacing(na, nb, v.name, float(dd), float(need),
                                        _location(cgeom[i], cgeom[j]))
    report.cut_spacing.extend(worst.values())


AREA_TOL = 1e-6  # um^2: a piece may be short of the layer's AREA by this much
# um: the pieces are merged on this grid, so that copper that touches in the layout (a DEF
# wire whose flat end sits on a pin's edge) touches in floating point too (300400 * 0.0005
# is 150.20000000000002, the pin's edge 150.2); far below any layout grid, and moving a
# vertex by it changes an area by much less than AREA_TOL
AREA_GRID = 1e-7
EOL_TURN = 89.99  # degrees: a line end turns outward by at least this at both of its corners


def _check_area_eol(items: _Items, report: CheckReport, core, radius, layer, net, routed, is_obst,
                    trees: dict) -> list:
    """(8) minimum area and (9) end-of-line spacing, on the copper of each net merged per
    layer; and the spacing table on it (`_merged_wide`), whose violations it returns as
    ((net, net or obstacle, layer), Spacing, location) for the caller's spacing list.

    A piece is the union of the net's copper on the layer (wires with their round ends,
    via metal, pins) that touches (on the AREA_GRID); pieces with no routed copper (a pin
    alone) are the design's and are not checked. A line end is an edge of a piece shorter
    than the rule's `width` whose two corners both turn outward by 90 degrees or more (the
    flat end of a wire, the side of a via pad or pin); the round ends of GDS paths and the
    chamfered ends of 45-degree DEF wires have no such edge and are not line ends. No
    copper of another net, and no obstacle, may overlap the area in front of it: the edge
    widened by `within` on both sides and pushed out by `spacing - tol`.
    """
    wide_viol: list = []
    for li, lt in enumerate(items.tech.layers):
        if not (lt.min_area or lt.end_of_line or lt.table):
            continue
        idx = np.flatnonzero((layer == li) & (net >= 0))
        if not len(idx):
            continue
        geoms = [core[k] if radius[k] <= 0 else core[k].buffer(radius[k], quad_segs=16) for k in idx]
        geoms = list(shapely.set_precision(np.array(geoms, dtype=object), AREA_GRID))
        by_net: dict[int, list[int]] = {}
        for pos, k in enumerate(idx):
            by_net.setdefault(int(net[k]), []).append(pos)
        pieces: list[tuple[int, Polygon, bool]] = []  # (net, merged piece, has routed copper)
        wired_of: dict[int, BaseGeometry] = {}  # net -> its routed copper on the layer
        pins_of: dict[int, BaseGeometry] = {}  # net -> its other (the design's) copper on the layer
        for ni in sorted(by_net):
            members = by_net[ni]
            merged = shapely.union_all([geoms[p] for p in members])
            wired = [geoms[p] for p in members if routed[idx[p]]]
            wired_u = shapely.union_all(wired) if wired else None
            if wired_u is not None:
                wired_of[ni] = wired_u
            pins_of[ni] = shapely.union_all([geoms[p] for p in members if not routed[idx[p]]])
            for part in shapely.get_parts(merged):
                if isinstance(part, Polygon) and not part.is_empty:
                    pieces.append((ni, part, wired_u is not None and part.intersects(wired_u)))
        if lt.min_area:
            for ni, part, wired in pieces:
                if wired and part.area < lt.min_area - AREA_TOL:
                    p = part.representative_point()
                    report.min_area.append(MinArea(items.net_names[ni], lt.name, round(float(part.area), 6),
                                                   float(lt.min_area), (round(p.x, 6), round(p.y, 6))))
        if lt.end_of_line:
            _check_eol(items, report, li, lt, pieces, idx, geoms, routed, is_obst, net, wired_of, pins_of)
        if lt.table and li in trees:
            wide_viol += _merged_wide(items, li, pieces, pins_of, core, radius, net, routed, is_obst, trees[li])
    return wide_viol


def _merged_wide(items: _Items, li: int, pieces: list, pins_of: dict, core, radius, net, routed, is_obst,
                 tree) -> list:
    """The spacing table on each net's merged copper on layer `li`, as DRC decks apply it: a
    row (width wi, spacing s) applies between the part of a merged piece at least wi wide
    (`_wide_part`: a wire overlapping its own pin side by side, say, is wider than either)
    and any other net's copper or obstacle, unless both are the design's (a wide part that
    lies within the net's pins, and another net's pin or an obstacle). Returns ((net,
    other, layer), Spacing, location) of each violation."""
    rules = items.rules
    t, base, lname = rules.table[li], rules.base[li], items.layer_names[li]
    idx, tr = tree
    out = []
    rad_max = float(radius[idx].max()) if len(idx) else 0.0
    for wi, row in zip(t.widths, t.spacings):
        s = max(base, max(row))
        if wi <= 0 or s <= base:
            continue
        cand = [(ni, part, wired) for ni, part, wired in pieces
                if min(part.bounds[2] - part.bounds[0], part.bounds[3] - part.bounds[1]) >= wi - 2 * TOL]
        if not cand:
            continue
        wide = _wide_part(np.array([part for _, part, _ in cand], dtype=object), wi)
        for (ni, _, wired), w in zip(cand, wide):
            if w.is_empty:
                continue
            pins = pins_of.get(ni)
            routed_part = wired and (pins is None or pins.is_empty or w.difference(pins).area > AREA_TOL)
            for q in idx[tr.query(w, predicate="dwithin", distance=s + rad_max)]:
                q = int(q)
                if net[q] == ni or not (routed_part or routed[q]):
                    continue
                d = float(shapely.distance(w, core[q])) - radius[q]
                if d <= TOUCH or d >= s - TOL:  # touching: a short, reported as one
                    continue
                ca = items.net_names[ni]
                cb = items.label[q] if is_obst[q] else items.net_names[net[q]]
                if not is_obst[q] and cb < ca:
                    ca, cb = cb, ca
                loc = _location(w, core[q].buffer(radius[q]) if radius[q] > 0 else core[q])
                out.append(((ca, cb, lname), Spacing(ca, cb, lname, max(d, 0.0), float(s)), loc))
    return out


EOL_ON_ROUTED = 1e-3  # um: a line end whose midpoint is this close to routed copper is the router's


def _check_eol(items: _Items, report: CheckReport, li: int, lt, pieces, idx, geoms, routed, is_obst, net,
               wired_of, pins_of) -> None:
    """A line end of routed copper (its midpoint on the net's routed copper) may have no
    foreign copper or obstacle in front. A line end of the design's own copper (a side of a
    pin) may have no routed copper of another net in front, beyond that net's own pins: what
    the design's shapes put in front of each other is the design's (as for pieces without
    routed copper), and a wire inside its own pin adds no copper there."""
    rule = lt.end_of_line
    depth = rule.spacing - TOL
    obst = [k for k in np.flatnonzero((np.array(items.layer) == li) & is_obst)]
    others = list(range(len(idx))) + [-1 - k for k in range(len(obst))]
    shapes = geoms + [items.core[k] for k in obst]
    tree = shapely.STRtree(shapes)
    worst: dict[tuple[str, str], EndOfLine] = {}
    for ni, part, wired in pieces:
        for a, b in line_ends(part, rule.width, EOL_TURN):
            (ax, ay), (bx, by) = a, b
            front = line_end_front(a, b, rule.within, depth)
            edge = LineString([a, b])
            mine = wired and shapely.distance(Point((ax + bx) / 2, (ay + by) / 2), wired_of[ni]) <= EOL_ON_ROUTED
            for q in tree.query(front, predicate="intersects"):
                o = others[int(q)]
                g = shapes[int(q)]
                if o >= 0:
                    k = int(idx[o])
                    if int(net[k]) == ni or not (mine or routed[k]):
                        continue
                    what = items.net_names[int(net[k])]
                    overlap = shapely.intersection(g, front)
                    if not mine:
                        overlap = overlap.difference(pins_of[int(net[k])])
                    if overlap.area <= 1e-9:
                        continue
                else:
                    if not mine:
                        continue
                    what = items.label[obst[-1 - o]]
                    if shapely.intersection(g, front).area <= 1e-9:
                        continue
                dist = float(shapely.distance(edge, g))
                key = (items.net_names[ni], what)
                if key not in worst or dist < worst[key].distance:
                    worst[key] = EndOfLine(items.net_names[ni], what, lt.name, round(dist, 6), float(rule.spacing),
                                           (round((ax + bx) / 2, 6), round((ay + by) / 2, 6)))
    report.end_of_line.extend(worst[k] for k in sorted(worst))


def _wide_rows(items: _Items, rules: _Rules, li: int, a: np.ndarray, b: np.ndarray, dist: np.ndarray,
               required: np.ndarray, core: np.ndarray, radius: np.ndarray, width: np.ndarray,
               local: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """Pairs (a, b) on layer `li` where a polygon of local width is involved: each row of the
    layer's spacing table (width wi, spacing s) applies between the part of one piece at
    least wi wide and the other piece; the row whose margin is worst replaces (dist,
    required). Returns them with the place each replaced row was measured (else None)."""
    t = rules.table[li]
    base = rules.base[li]
    measured = dist
    dist, required = dist.copy(), required.copy()
    near: list = [None] * len(a)
    pairs = np.flatnonzero(local[a] | local[b])
    if not len(pairs):
        return dist, required, near
    for wi, row in zip(t.widths, t.spacings):
        s = max(base, max(row))
        if wi <= 0 or s <= base:
            continue
        wide: dict[int, BaseGeometry | None] = {}
        ids = np.array(sorted({int(k) for k in np.concatenate([a[pairs], b[pairs]]) if local[k]}), dtype=int)
        geoms = np.array([core[k] for k in ids], dtype=object)
        x0, y0, x1, y1 = shapely.bounds(geoms).T
        fits = np.minimum(x1 - x0, y1 - y0) >= wi - 2 * TOL  # else nothing in it is that wide
        if fits.any():
            for k, g in zip(ids[fits], _wide_part(geoms[fits], wi)):
                wide[int(k)] = None if g.is_empty else g
        for k in pairs:
            i, j = int(a[k]), int(b[k])
            if measured[k] <= TOUCH and items.kind[i] != _OBST and items.kind[j] != _OBST:
                continue  # a short
            for p, q in ((i, j), (j, i)):
                if local[p]:
                    part = wide.get(p)
                    if part is None:
                        continue
                    d = float(shapely.distance(part, core[q])) - radius[q]
                elif width[p] >= wi - 1e-9:
                    part, d = core[p], float(measured[k])
                else:
                    continue
                if d - s < dist[k] - required[k]:
                    dist[k], required[k] = d, s
                    near[k] = _location(part, core[q].buffer(radius[q]) if radius[q] > 0 else core[q])
    return dist, required, near


def _location(a: BaseGeometry, b: BaseGeometry) -> tuple[float, float]:
    line = shapely.shortest_line(a, b)
    (xa, ya), (xb, yb) = line.coords[0], line.coords[-1]
    return (round((xa + xb) / 2.0, 6), round((ya + yb) / 2.0, 6))


# --------------------------------------------------------------------------- public API


def check_result_geometry(
    design: Design,
    nets: Mapping[str, Mapping[str, BaseGeometry]],
    vias: Mapping[str, Iterable[tuple[int, BaseGeometry | tuple[float, float]]]] | None = None,
    failed_nets: Iterable[str] = (),
    report: CheckReport | None = None,
) -> CheckReport:
    """Check copper given as geometry: ``nets[net][layer_name]`` is that net's copper.

    Polygons are taken as they are; LineStrings and Points as wire spines of their layer's
    width (round caps and joins). Copper of a net on one layer connects where it touches;
    layers connect only through ``vias[net]``, a list of ``(pair, where)``: the via
    ``Tech.via(pair)`` joining layers ``pair`` and ``pair + 1``; ``where`` an (x, y) centre
    (the via's bottom metal, cut and top metal rectangles there), or a polygon that is metal
    on both layers and the cut. Design pins and obstacles are added here.
    """
    report = report if report is not None else CheckReport()
    items = _Items(design)
    items.add_design()
    names = {n.name for n in design.nets}
    for name, per_layer in nets.items():
        ni = items.net_id(name)
        if name not in names:
            report.malformed.append(Malformed(f"net {name!r}", "copper of a net not in the design"))
        for lname, geom in per_layer.items():
            li = items.layer_ix.get(lname)
            if li is None:
                report.malformed.append(Malformed(f"net {name!r}", f"copper on unknown layer {lname!r}"))
                continue
            items.add_geometry(ni, li, geom, _OTHER)
    for name, vlist in (vias or {}).items():
        ni = items.net_id(name)
        for pair, where in vlist:
            v = items.tech.via(int(pair))
            if v is None:
                report.malformed.append(Malformed(f"via of net {name!r}", f"no via joins layers {pair} and {int(pair) + 1}"))
                continue
            if isinstance(where, BaseGeometry):
                for li in (v.lower, v.upper):
                    items.add_geometry(ni, li, where, _VIA, items.new_group())
                items.add_cut(ni, v.pair, where)
            else:
                items.add_via(ni, v.pair, float(where[0]), float(where[1]))
    return _check_items(items, report, failed_nets)


def _dbox(b) -> tuple[float, float, float, float]:
    return (float(b.left), float(b.bottom), float(b.right), float(b.top))


def _size_ok(bb, rect) -> bool:
    # the writer rounds each side of a via rect to the grid on its own: 1 dbu either way
    return (abs(bb.width() - (rect[2] - rect[0])) <= TOL + 1e-9
            and abs(bb.height() - (rect[3] - rect[1])) <= TOL + 1e-9)


def _top_cell(layout, cell: str | None, what: str):
    """The cell to check: `cell` if given, else the layout's single top cell."""
    if cell is not None:
        if not layout.has_cell(cell):
            names = sorted(c.name for c in layout.top_cells())
            raise CheckError("--cell", f"{what} has no cell named {cell!r} (top cells: {', '.join(names) or 'none'})")
        return layout.cell(cell)
    tops = layout.top_cells()
    if len(tops) != 1:
        names = sorted(c.name for c in tops)
        if not names:
            raise CheckError("", f"{what} holds no cell")
        raise CheckError("--cell", f"{what} has {len(names)} top cells ({', '.join(names[:8])}"
                         f"{', ...' if len(names) > 8 else ''}): choose one with --cell")
    return tops[0]


def check_gds(design: Design, gds_path, failed_nets: Iterable[str] = (), cell: str | None = None) -> CheckReport:
    """Read a routed GDS (or OASIS) layout with KLayout and check it against the design.

    The layout may come from any tool that draws the design's layers (GDS numbers as
    `era_route.outputs.gds` writes them) and names each piece of copper by GDS property 1.
    Paths of any end style, boxes and polygons are checked as the exact shapes they are.
    ``cell``: the cell to check, with everything below it [default: the single top cell;
    `CheckError` if there are several]. ``failed_nets``: names of nets the router gave up
    on; they are not reported as opens (their pins still count as copper for shorts and
    spacing).
    """
    report = CheckReport()
    layout = db.Layout()
    layout.read(str(gds_path))
    if abs(layout.dbu - 0.001) > 1e-12:
        report.notes.append(f"dbu is {layout.dbu} um (coordinates are read in um)")
    top = _top_cell(layout, cell, str(gds_path))
    report.cell = top.name

    items = _Items(design)
    items.add_design()
    tech = items.tech
    design_nets = {n.name for n in design.nets}

    roles: dict[tuple[int, int], tuple[str, int]] = {}
    for i, layer in enumerate(design.layers):
        L, D = layer.gds
        for role, key in (("wire", (L, D)), ("pin", (L, D + 1)), ("obstacle", (L, D + 2))):
            roles.setdefault(key, (role, i))
    for j, vt in enumerate(tech.vias):
        if vt is None:
            continue
        if vt.gds in roles and roles[vt.gds][0] != "via":
            report.notes.append(f"via {vt.name} gds {vt.gds} collides with a layer's; read as {roles[vt.gds][0]}")
        roles.setdefault(vt.gds, ("via", j))

    # the metal rectangles of the vias on each layer: a box of that size is (most likely) a
    # via's metal, attached at the via's centre
    via_metal: dict[int, dict[tuple[float, float], tuple[float, float]]] = {}
    for vt in tech.vias:
        if vt is not None:
            for li, r in ((vt.lower, vt.bottom), (vt.upper, vt.top)):
                via_metal.setdefault(li, {})[(round(r[2] - r[0], 3), round(r[3] - r[1], 3))] = (r[0], r[1])

    def via_centre(li: int, bb) -> BaseGeometry | None:
        off = via_metal.get(li, {}).get((round(bb[2] - bb[0], 3), round(bb[3] - bb[1], 3)))
        return None if off is None else Point(bb[0] - off[0], bb[1] - off[1])

    unknown_nets: set[str] = set()
    narrow: list = []  # boxes and polygons narrower than the width alone: `_settle_widths`
    for lidx in layout.layer_indexes():
        info = layout.get_info(lidx)
        key = (info.layer, info.datatype)
        role = roles.get(key)
        if role is None:
            if key != (0, 0):
                it = layout.begin_shapes(top.cell_index(), lidx)
                if not it.at_end():
                    report.notes.append(f"shapes on GDS layer {key[0]}/{key[1]} ignored")
            continue
        rname, ri = role
        if rname == "obstacle":
            continue
        vt: ViaTech | None = tech.via(ri) if rname == "via" else None
        lname = f"via {vt.name}" if vt is not None else design.layers[ri].name
        w = 0.0 if vt is not None else items.rules.width[ri]
        it = layout.begin_shapes(top.cell_index(), lidx)
        while not it.at_end():
            shape = it.shape()
            trans = it.dtrans()
            itrans = it.trans()
            prop = shape.property(1)
            if prop is None:  # a shape of a cell placed for a net (a via cell): the instance's net
                for el in reversed(it.path()):
                    prop = el.inst().property(1)
                    if prop is not None:
                        break
            it.next()
            if shape.is_text():
                continue
            if not (shape.is_path() or shape.is_box() or shape.is_polygon() or shape.is_simple_polygon()):
                continue
            net = None if prop is None else str(prop)
            if rname == "pin":
                if net is None:
                    report.unknown.append(Unknown(f"{lname} pins", "pin", _dbox(shape.dbbox().transformed(trans))))
                continue
            if net is None:
                k = "wire" if shape.is_path() else ("via" if vt is not None else ("box" if shape.is_box() else "polygon"))
                report.unknown.append(Unknown(lname, k, _dbox(shape.dbbox().transformed(trans))))
                continue
            if net not in design_nets and net not in unknown_nets:
                unknown_nets.add(net)
                report.malformed.append(Malformed(f"net {net!r}", "copper of a net not in the design"))
            ni = items.net_id(net)
            if vt is not None:  # a via cut
                bb = shape.dbbox().transformed(trans)
                if not shape.is_box() or not _size_ok(bb, vt.cut):
                    c = vt.cut
                    report.malformed.append(Malformed(
                        f"via {vt.name} of net {net!r} at {_fmt_pt((bb.center().x, bb.center().y))}",
                        f"expected a {c[2] - c[0]:g} x {c[3] - c[1]:g} um cut box, got "
                        f"{bb.width():.4f} x {bb.height():.4f}" + ("" if shape.is_box() else " non-box"),
                    ))
                if shape.is_box():
                    items.add_cut_box(ni, vt.pair, _dbox(bb))
                else:
                    items.add_cut(ni, vt.pair, _dpolygon_to_shapely(shape.dpolygon.transformed(trans)))
                continue
            if shape.is_path():
                dpath = shape.dpath.transformed(trans)
                pts = [(p.x, p.y) for p in dpath.each_point()]
                width = dpath.width
                if width < w - TOL:
                    report.width.append(Width(net, lname, width, w, pts[0] if pts else (0.0, 0.0)))
                if dpath.round and pts:
                    g = items.add_spine(ni, ri, pts, width / 2.0, _WIRE)
                    if len(set(pts)) > 2:
                        # KLayout mitres the interior joins of a multi-point path: there its
                        # copper pokes out beyond the round-joined spine, so add the path's
                        # polygon around each interior point (its ends stay exact discs)
                        joins = shapely.union_all([Point(p).buffer(2.0 * width) for p in pts[1:-1]])
                        corner = _dpolygon_to_shapely(dpath.polygon()).intersection(joins)
                        if not corner.is_empty:
                            items.add_geometry(ni, ri, corner, _WIRE, g, width=width)
                else:  # flat or square ends (any extension): the path's exact polygon
                    spine = LineString(pts) if len(set(pts)) > 1 else Point(pts[0]) if pts else None
                    poly = _dpolygon_to_shapely(dpath.polygon())
                    first = len(items.core)
                    items.add_geometry(ni, ri, poly, _WIRE, width=width)
                    for k in range(first, len(items.core)):
                        items.anchor[k] = spine
            elif shape.is_box() and trans.is_ortho():  # via metal, patches: copper as drawn
                bb = _dbox(shape.dbbox().transformed(trans))
                if min(bb[2] - bb[0], bb[3] - bb[1]) < w - TOL:
                    narrow.append((ni, ri, net, lname, w, bb))
                items.add_box(ni, ri, bb, _OTHER, anchor=via_centre(ri, bb))
            else:
                geom = _dpolygon_to_shapely(shape.dpolygon.transformed(trans))
                if _width_fault(db.Region(shape.polygon.transformed(itrans)), w, layout.dbu) is not None:
                    narrow.append((ni, ri, net, lname, w, geom.bounds))
                items.add_geometry(ni, ri, geom, _OTHER)
    _settle_widths(items, narrow, report)
    return _check_items(items, report, failed_nets)


def _width_fault(region: db.Region, w: float, dbu: float, near: db.Region | None = None):
    """The narrowest place where `region` (integer, in dbu) is narrower than `w` (KLayout's
    width check), among those that touch `near` if given; None if there is none."""
    worst = None
    # projection metrics: only facing edges count, not the chamfered corners of a 45-degree end
    for ep in region.width_check(int(round((w - TOL) / dbu)), False, db.Metrics.Projection).each():
        if near is not None and not near.interacting(db.Region(ep.bbox())).count():
            continue
        if worst is None or ep.distance() < worst.distance():
            worst = ep
    return worst


WIDTH_DBU = 0.0001  # um: the grid on which `_settle_widths` measures merged copper


def _settle_widths(items: "_Items", narrow: list, report: CheckReport) -> None:
    """Judge the boxes and polygons that are narrower than their layer's width alone on
    their net's merged copper on the layer, as the KLayout engine does (`drc._Read.
    settle_widths`): a piece of a wire (a DEF segment shorter than its width, read as a box;
    a LEF via's pad under a wider wire) is as wide as the copper it is part of. Reported
    where the merged copper is still narrow at the piece. `narrow`: (net id, layer, net
    name, layer name, width, bounds)."""
    if not narrow:
        return
    items.flush()
    wanted = {(ni, ri) for ni, ri, *_ in narrow}
    pieces: dict[tuple[int, int], list[int]] = {}
    for k, key in enumerate(zip(items.net, items.layer)):
        if key in wanted:
            pieces.setdefault(key, []).append(k)
    merged: dict[tuple[int, int], db.Region] = {}
    d = WIDTH_DBU
    for ni, ri, net, lname, w, bb in narrow:
        if (ni, ri) not in merged:
            copper = [items.core[k].buffer(items.radius[k], quad_segs=64) if items.radius[k] > 0 else items.core[k]
                      for k in pieces[(ni, ri)]]
            merged[(ni, ri)] = db.Region([_shapely_to_dpolygon(part).to_itype(d)
                                          for part in shapely.get_parts(shapely.union_all(copper))
                                          if isinstance(part, Polygon) and not part.is_empty])
        near = db.Region(db.DBox(*bb).enlarged(TOL, TOL).to_itype(d))
        worst = _width_fault(merged[(ni, ri)], w, d, near)
        if worst is not None:
            c = worst.bbox().center()
            report.width.append(Width(net, lname, worst.distance() * d, w, (c.x * d, c.y * d)))


def _unescape(name: str) -> str:
    """A DEF name without its escape backslashes: ``a\\[1\\]`` and ``a[1]`` are one net."""
    return name.replace("\\", "")


def _inst_transforms(inst) -> list:
    """The placements of a (possibly arrayed) instance, as DCplxTrans."""
    t = inst.dcplx_trans
    if not inst.is_regular_array():
        return [t]
    a, b = inst.da, inst.db
    return [db.DCplxTrans(a * i + b * k) * t
            for i in range(max(inst.na, 1)) for k in range(max(inst.nb, 1))]


_DEF_VIA_ORIENT = {"N", "S", "E", "W", "FN", "FS", "FE", "FW"}
_DEF_ROUTE_START = {"ROUTED", "FIXED", "COVER", "NOSHIELD"}


def _def_rename(text: str) -> tuple[str, dict[str, str]]:
    """Names KLayout's DEF reader cannot take, replaced by placeholders: (new text, {placeholder:
    name}). A name ending in a backslash (qflow's escaped Verilog names, ``\\foo.bar$buf0\\``)
    escapes the white space after it for the reader, which then runs into the next token."""
    bad = sorted({m.group() for m in re.finditer(r"\S+", text)
                  if (len(m.group()) - len(m.group().rstrip("\\"))) % 2 == 1})
    if not bad:
        return text, {}
    base = "ERA_DEFNAME_"
    while base in text:
        base = "_" + base
    to_new = {name: f"{base}{k}" for k, name in enumerate(bad)}
    new = re.sub(r"\S+", lambda m: to_new.get(m.group(), m.group()), text)
    return new, {v: k for k, v in to_new.items()}


def _def_statements(text: str, section: str) -> Iterable[list[str]]:
    """The ';'-separated statements of a DEF section (NETS, SPECIALNETS), '#' comments dropped."""
    m = re.search(rf"(?m)^\s*{section}\b[^;]*;(.*?)^\s*END\s+{section}\b", text, re.S)
    if m is None:
        return
    toks: list[str] = []
    for line in m.group(1).splitlines():
        for tok in re.findall(r'"[^"]*"|;|[^\s;]+', line):
            if tok.startswith("#"):
                break
            if tok == ";":
                if toks:
                    yield toks
                toks = []
            else:
                toks.append(tok)
    if toks:
        yield toks


def _def_vias(text: str) -> tuple[int, dict[tuple[str, int, int], list[str]], set[str]]:
    """(DEF units per um, {(via name, x, y in DEF units): [net, ...]} of every via the NETS and
    SPECIALNETS routing places, the nets of SPECIALNETS). A via belongs to the net whose
    routing statement names it, also when it stands alone at one point."""
    m = re.search(r"UNITS\s+DISTANCE\s+MICRONS\s+(\d+)", text)
    units = int(m.group(1)) if m else 1000
    out: dict[tuple[str, int, int], list[str]] = {}
    special: set[str] = set()
    for section in ("NETS", "SPECIALNETS"):
        for st in _def_statements(text, section):
            if len(st) < 2 or st[0] != "-":
                continue
            net = st[1]
            if section == "SPECIALNETS":
                special.add(net)
            routing, need_layer, need_width, pt = False, False, False, None
            i = 2
            while i < len(st):
                tok = st[i]
                i += 1
                if tok == "+":
                    kw = st[i] if i < len(st) else ""
                    i += 1
                    if kw in _DEF_ROUTE_START:
                        routing, need_layer, pt = True, True, None
                    elif kw in ("SHAPE", "STYLE", "MASK") and routing:
                        i += 1
                    else:
                        routing = False
                    continue
                if not routing:
                    continue
                if tok == "NEW":
                    need_layer, pt = True, None
                elif need_layer:
                    need_layer, need_width = False, section == "SPECIALNETS"
                elif tok == "(":
                    need_width = False
                    j = st.index(")", i) if ")" in st[i:] else len(st)
                    vals = st[i:j]
                    i = j + 1
                    if len(vals) >= 2:
                        x = pt[0] if vals[0] == "*" and pt else _def_int(vals[0])
                        y = pt[1] if vals[1] == "*" and pt else _def_int(vals[1])
                        if x is not None and y is not None:
                            pt = (x, y)
                elif need_width and _def_int(tok) is not None:
                    need_width = False
                elif tok in ("MASK", "TAPERRULE", "STYLE"):
                    i += 1
                elif tok == "RECT":  # RECT ( dx1 dy1 dx2 dy2 ): a patch at the last point
                    j = st.index(")", i) if ")" in st[i:] else len(st)
                    i = j + 1
                elif tok in ("TAPER", "VIRTUAL", "DO", "BY", "STEP"):
                    continue
                elif pt is not None and _def_int(tok) is None:
                    out.setdefault((tok, pt[0], pt[1]), []).append(net)
                    if i < len(st) and st[i] in _DEF_VIA_ORIENT:
                        i += 1
    return units, out, special


def _def_int(tok: str) -> int | None:
    try:
        return int(round(float(tok)))
    except ValueError:
        return None


def check_def(design: Design, def_path, lef_paths: Iterable, failed_nets: Iterable[str] = ()) -> CheckReport:
    """Read a routed DEF (with its LEF files) through KLayout's LEF/DEF reader and check it.

    Wires are the routing of the NETS section, and the SPECIALNETS routing of the design's
    signal nets (routers write pin stubs there); special wiring of other nets (power) is the
    design's obstacles. The reader gives each piece as a path or polygon with the net name
    as property 1, the width the DEF or the LEF layer gives and the ends the DEF asks for
    (flat at an extension of 0, half a width beyond the point by default, octagons on
    45-degree pieces), so the checker takes their exact polygons, and checks them with the
    same per-layer rules as `check_gds`. Net names are matched through the renaming a DEF
    needs (`_def_spelling`) and its escapes (``a\\[1\\]`` is ``a[1]``, both ways); names
    ending in a backslash, which KLayout's reader cannot take, are renamed in a temporary
    copy and mapped back. Vias are instances of the reader's via cells (``VIA_<name>``),
    drawn from the LEF VIA: metal on the design's layers, cuts on the LEF cut layer between
    them. A via belongs to the net whose routing places it (read from the DEF text); one the
    text does not account for belongs to the net whose copper its metal touches (touching
    two nets is a short). Its cuts are checked as in `check_gds` (enclosure, cut spacing).
    Pins and obstacles come from the design, as for `check_gds`; cell geometry and IO pin
    shapes are not read.
    """
    import tempfile

    report = CheckReport()
    with open(def_path, encoding="utf-8", errors="surrogateescape", newline="") as fh:
        text = fh.read()
    text, renamed = _def_rename(text)
    units, text_vias, special_nets = _def_vias(text)
    opt = db.LoadLayoutOptions()
    cfg = opt.lefdef_config  # a copy: assign it back below
    cfg.read_lef_with_def = False
    cfg.lef_files = [str(Path(f).resolve()) for f in lef_paths]
    cfg.macro_resolution_mode = 1
    cfg.dbu = 1.0 / units  # the DEF's own grid, exactly
    for flag in ("produce_lef_pins", "produce_obstructions",
                 "produce_blockages", "produce_lef_labels", "produce_fills",
                 "produce_regions", "produce_placement_blockages"):
        setattr(cfg, flag, False)
    cfg.produce_pins = cfg.produce_labels = True  # (on layers of their own, ignored; else KLayout warns)
    cfg.produce_routing = True
    cfg.produce_special_routing = True
    cfg.special_routing_suffix = _SPNET
    cfg.special_routing_datatype = 5  # its own layers, not merged into the regular routing
    cfg.produce_via_geometry = True
    prefix = cfg.via_cellname_prefix
    opt.lefdef_config = cfg
    layout = db.Layout()
    if renamed:
        with tempfile.TemporaryDirectory(prefix="era-route-check-") as tmp:
            copy = Path(tmp) / Path(def_path).name
            with open(copy, "w", encoding="utf-8", errors="surrogateescape", newline="") as fh:
                fh.write(text)
            layout.read(str(copy), opt)
    else:
        layout.read(str(def_path), opt)
    top = layout.top_cell()
    if top is None or not top.name:  # KLayout reads any text as an empty DEF
        raise RuntimeError("no DESIGN statement in it: not a DEF file")
    top_name = renamed.get(top.name, top.name)
    report.cell = top_name
    if top_name != design.name and _unescape(top_name) != _unescape(design.name):
        report.malformed.append(Malformed("DESIGN", f"is {top_name!r}, the design is {design.name!r}"))

    items = _Items(design)
    items.add_design()
    design_nets = {n.name for n in design.nets}
    # DEF cannot spell every name, and escapes some characters: the DEF spelling, without
    # escapes -> the design's name
    from_def: dict[str, str] = {}
    for name in sorted(design_nets):
        keys = {_unescape(name), _unescape(_def_spelling(name))}
        for k in sorted(keys):
            other = from_def.get(k)
            if other is not None and other != name:
                report.malformed.append(Malformed(f"net {name!r}", f"its DEF spelling {k!r} is also "
                                                  f"{other!r}'s: the DEF cannot tell them apart"))
                continue
            from_def[k] = name

    def net_name(raw: str) -> str:
        """The design's name of a net as KLayout (or the DEF text) spells it."""
        raw = renamed.get(raw, raw)
        return from_def.get(_unescape(raw), raw)

    special_only = {net_name(n) for n in special_nets} - design_nets  # power: the design's obstacles
    unknown_nets: set[str] = set()
    narrow: list = []  # boxes and polygons narrower than the width alone: `_settle_widths`
    rules = items.rules
    dbu = layout.dbu
    layer_of: dict[int, int] = {}
    for lidx in layout.layer_indexes():
        name = layout.get_info(lidx).name
        base = name[:-len(_SPNET)] if name.endswith(_SPNET) else name
        if base in items.layer_ix:
            layer_of[lidx] = items.layer_ix[base]
    for lidx, ri in layer_of.items():
        lname = design.layers[ri].name
        w = rules.width[ri]
        for shape in top.shapes(lidx).each():
            if shape.is_text() or not (shape.is_path() or shape.is_box() or shape.is_polygon()
                                       or shape.is_simple_polygon()):
                continue
            prop = shape.property(1)
            bb = _dbox(shape.dbbox())
            if prop is None:
                report.unknown.append(Unknown(lname, "wire" if shape.is_path() else "polygon", bb))
                continue
            net = net_name(str(prop))
            if net in special_only:
                continue
            if net not in design_nets and net not in unknown_nets:
                unknown_nets.add(net)
                report.malformed.append(Malformed(f"net {net!r}", "copper of a net not in the design"))
            ni = items.net_id(net)
            geom = _dpolygon_to_shapely(shape.dpolygon)
            if geom.is_empty:  # a zero-length special wire without extension: no copper
                continue
            anchor = None
            if shape.is_path():
                sw = shape.dpath.width
                pts = [(p.x, p.y) for p in shape.dpath.each_point()]
                anchor = LineString(pts) if len(set(pts)) > 1 else Point(pts[0])
                if sw < w - TOL:
                    report.width.append(Width(net, lname, sw, w, pts[0]))
            else:
                if _width_fault(db.Region(shape.polygon), w, dbu) is not None:
                    narrow.append((ni, ri, net, lname, w, geom.bounds))
                sw = _geom_width(geom) if shape.is_box() or _is_rect(geom) else None
            items.add(ni, ri, geom, 0.0, _WIRE, items.new_group(), width=sw, anchor=anchor)

    # vias: each instance's metal on the design's layers, its cuts on the layers between
    items.flush()
    obstacles = []
    for li in range(len(design.layers)):
        shapes = [items.core[k] for k in range(len(items.core)) if items.layer[k] == li and items.kind[k] == _OBST]
        obstacles.append(shapely.union_all(shapes).buffer(TOL) if shapes else None)
    trees = {}
    for li in range(len(design.layers)):
        idx = [k for k in range(len(items.core)) if items.layer[k] == li and items.net[k] >= 0]
        trees[li] = (idx, shapely.STRtree([items.core[k] for k in idx]) if idx else None)
    reach = max(rules.width) if rules.width else 0.0
    cells: dict[int, tuple[list, list]] = {}  # via cell -> (metal [(layer, geom)], cuts [geom])
    n_cuts_unpaired = 0
    placed = []  # (via name, pair, metal [(layer, geom)], cuts [geom], centre, net from the text)
    for inst in top.each_inst():
        cell = inst.cell
        if not cell.name.startswith(prefix):
            continue
        if cell.cell_index() not in cells:
            metal, cuts = [], []
            for lidx in layout.layer_indexes():
                ri = layer_of.get(lidx)
                for shape in cell.shapes(lidx).each():
                    if shape.is_box() or shape.is_polygon() or shape.is_simple_polygon() or shape.is_path():
                        (metal if ri is not None else cuts).append((ri, _dpolygon_to_shapely(shape.dpolygon)))
            cells[cell.cell_index()] = (metal, cuts)
        metal0, cuts0 = cells[cell.cell_index()]
        if not metal0:
            continue
        lays = sorted({ri for ri, _ in metal0})
        pair = lays[0] if len(lays) == 2 and lays[1] == lays[0] + 1 and items.tech.via(lays[0]) else None
        vname = cell.name[len(prefix):]
        for trans in _inst_transforms(inst):
            mat = _affine(trans)
            c = (trans.disp.x, trans.disp.y)
            owners = text_vias.get((vname, int(round(c[0] * units)), int(round(c[1] * units))))
            owner = net_name(owners.pop(0)) if owners else None
            if owner in special_only:
                continue  # a power net's via: part of the design's obstacles
            placed.append((vname, pair,
                           [(ri, shapely.affinity.affine_transform(g, mat)) for ri, g in metal0],
                           [shapely.affinity.affine_transform(g, mat) for _, g in cuts0], Point(c), owner))
    # a via the text does not account for: the net of the wire or pin copper its metal
    # touches, directly or through the vias it touches (a via stack between two layers'
    # wires, or down onto a pin)
    direct: list[set[int]] = []
    for _, _, metal, _, _, owner in placed:
        nets: set[int] = set()
        if owner is not None:
            direct.append({items.net_id(owner)})
            continue
        for ri, geom in metal:
            idx, tree = trees[ri]
            if tree is None:
                continue
            for k in tree.query(geom, predicate="dwithin", distance=reach):
                k = idx[int(k)]
                if shapely.distance(items.core[k], geom) - items.radius[k] <= TOUCH:
                    nets.add(items.net[k])
        direct.append(nets)
    stack = _UnionFind(len(placed))
    for li in range(len(design.layers)):
        owner_of = [v for v, p in enumerate(placed) for ri, _ in p[2] if ri == li]
        geoms = [g for p in placed for ri, g in p[2] if ri == li]
        if len(geoms) < 2:
            continue
        qa, qb = shapely.STRtree(geoms).query(geoms, predicate="dwithin", distance=TOUCH)
        for a, b in zip(qa[qa < qb], qb[qa < qb]):
            if owner_of[a] != owner_of[b] and (placed[owner_of[a]][5] is None or placed[owner_of[b]][5] is None):
                stack.union(owner_of[a], owner_of[b])
    cluster: dict[int, set[int]] = {}
    for v, nets in enumerate(direct):
        if placed[v][5] is None:
            cluster.setdefault(stack.find(v), set()).update(nets)
    for v, (vname, pair, metal, cuts, centre, owner) in enumerate(placed):
        if owner is not None:
            ni = items.net_id(owner)
            if owner not in design_nets and owner not in unknown_nets:
                unknown_nets.add(owner)
                report.malformed.append(Malformed(f"net {owner!r}", "copper of a net not in the design"))
        else:
            nets = cluster.get(stack.find(v), set())
            if not nets:
                if all(obstacles[ri] is not None and obstacles[ri].covers(geom) for ri, geom in metal):
                    continue  # part of an obstacle (a special net's via in an imported design)
                bb = shapely.bounds(shapely.union_all([g for _, g in metal]))
                report.unknown.append(Unknown(f"via {vname}", "via", tuple(map(float, bb))))
                continue
            ni = min(direct[v]) if direct[v] else min(nets)  # touching several nets: a short, found below
        if pair is None or not cuts:  # its metal is all one piece of copper
            if cuts:
                n_cuts_unpaired += 1
            g = items.new_group()
            for ri, geom in metal:
                items.add(ni, ri, geom, 0.0, _VIA, g, anchor=centre)
            continue
        for ri, geom in metal:
            items.add(ni, ri, geom, 0.0, _VIA, items.new_group(), anchor=centre)
        vid = items.new_via()
        for ri, geom in metal:  # a LEF via's pad narrower than the layer's wire: on the merged copper
            w = rules.width[ri]
            if _is_rect(geom) and _geom_width(geom) < w - TOL:
                narrow.append((ni, ri, items.net_names[ni], design.layers[ri].name, w, geom.bounds))
        for cg in cuts:
            items.add_cut(ni, pair, cg, via=vid)
    if n_cuts_unpaired:
        report.notes.append(f"{n_cuts_unpaired} vias not between two adjacent design layers: "
                            "their cuts are not checked")
    _settle_widths(items, narrow, report)
    return _check_items(items, report, failed_nets)


def _affine(t) -> list[float]:
    """A KLayout DCplxTrans as a Shapely affine matrix [a, b, d, e, xoff, yoff]."""
    m = db.DCplxTrans(t)
    p0 = m * db.DPoint(0, 0)
    px = m * db.DPoint(1, 0)
    py = m * db.DPoint(0, 1)
    return [px.x - p0.x, py.x - p0.x, px.y - p0.y, py.y - p0.y, p0.x, p0.y]


def _is_rect(g: BaseGeometry) -> bool:
    if not isinstance(g, Polygon) or g.interiors:
        return False
    x0, y0, x1, y1 = g.bounds
    return abs(g.area - (x1 - x0) * (y1 - y0)) <= 1e-9 * max(1.0, (x1 - x0) * (y1 - y0))


def _def_spelling(name: str) -> str:
    """How a net name appears in a DEF era-route writes (DEF has no quoting): whitespace, ';'
    and parentheses become '_', and a name starting with '-' or '*' gets a leading '_'."""
    out = "".join("_" if ch.isspace() or ch in ";()" else ch for ch in name)
    return "_" + out if (not out or out[0] in "-*") else out


def _shapely_to_dpolygon(poly: Polygon) -> db.DPolygon:
    """A Shapely polygon (holes and all) as a KLayout DPolygon, in um."""
    dp = db.DPolygon([db.DPoint(x, y) for x, y in poly.exterior.coords[:-1]])
    for hole in poly.interiors:
        dp.insert_hole([db.DPoint(x, y) for x, y in hole.coords[:-1]])
    return dp


def _dpolygon_to_shapely(poly) -> Polygon:
    hull = [(p.x, p.y) for p in poly.each_point_hull()]
    holes = [[(p.x, p.y) for p in poly.each_point_hole(h)] for h in range(poly.holes())]
    g = Polygon(hull, holes)
    return g if g.is_valid else g.buffer(0)
