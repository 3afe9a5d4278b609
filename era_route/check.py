"""Independent design-rule and connectivity checker for a routed design.

This module shares no code with the router: it reads the GDS file the router wrote back
with KLayout, rebuilds the copper with Shapely, and compares it with the `Design`.

GDS conventions (what the writer produces; top cell = ``design.name``, dbu 0.001 um):

* for every design layer with ``gds = (L, D)``:
  - ``(L, D)``: routed wires, PATHS of width ``rules.wire_width`` with round ends, GDS user
    property 1 = net name. Text labels on this layer are ignored.
  - ``(L, D+1)``: pins (boxes, property 1 = net name). The checker takes pin copper from the
    design, not from these shapes; they are only checked for a net property.
  - ``(L, D+2)``: obstacles. Ignored here: obstacles come from ``design.obstacles``.
* vias: boxes on ``design.vias[i].gds``, property 1 = net name; a via square is metal on
  both of its layers (``vias[i].lower`` and ``vias[i].upper``).
* ``(0, 0)``: die outline, ignored.

Geometry is kept exact: a round-ended path is its spine (split into segments) plus a radius
``width / 2`` (i.e. ``LineString(spine).buffer(width / 2)`` with round caps and joins), so the
distance between two pieces of copper is ``distance(core_a, core_b) - r_a - r_b`` with no
polygon approximation. Point pins are a disc of radius ``wire_width / 2``; rect pins, vias and
obstacles are polygons (radius 0).

Rules checked (``tol`` = 0.001 um, the GDS grid):

1. shorts: copper of two different nets touching or overlapping on one layer;
2. spacing: copper of different nets, and copper and obstacles, on one layer at least
   ``rules.spacing - tol`` apart (pairs made only of design pins and obstacles are the
   design's business and are not reported);
3. opens: all pins of a net in one connected component of its copper (touching within a
   layer; a via joins its two layers);
4. off-die: every routed shape (its real, round-capped extent) inside ``design.die``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, NamedTuple, Sequence

import klayout.db as db
import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.geometry.base import BaseGeometry

from .model import Design

TOL = 0.001  # um: GDS database unit; spacing may be short by this much
TOUCH = 1e-6  # um: copper closer than this touches (connects, or shorts)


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


class Malformed(NamedTuple):
    what: str
    detail: str


@dataclass
class CheckReport:
    shorts: list[Short] = field(default_factory=list)
    spacing: list[Spacing] = field(default_factory=list)  # one per (a, b, layer), the worst
    spacing_locations: list[tuple[float, float]] = field(default_factory=list)  # parallel
    opens: list[Open] = field(default_factory=list)
    off_die: list[OffDie] = field(default_factory=list)
    width: list[Width] = field(default_factory=list)  # copper narrower than rules.wire_width
    unknown: list[Unknown] = field(default_factory=list)  # shapes without a net property
    malformed: list[Malformed] = field(default_factory=list)  # breaks the GDS conventions
    notes: list[str] = field(default_factory=list)  # informational; do not affect `ok`
    stats: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not (
            self.shorts
            or self.spacing
            or self.opens
            or self.off_die
            or self.width
            or self.unknown
            or self.malformed
        )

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
        for rows in (self.opens, self.off_die, self.width):
            for v in rows:
                add(v.net)
        return out

    def summary(self, limit: int = 10) -> str:
        head = "check: OK" if self.ok else "check: FAILED"
        counts = ", ".join(
            f"{len(getattr(self, k))} {k.replace('_', '-')}"
            for k in ("shorts", "spacing", "opens", "off_die", "width", "unknown", "malformed")
        )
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


# --------------------------------------------------------------------------- copper items

_PIN, _WIRE, _VIA, _OBST, _OTHER = "pin", "wire", "via", "obstacle", "copper"


class _Items:
    """Flat columns of copper/obstacle pieces: core geometry + radius, per layer."""

    def __init__(self, design: Design) -> None:
        self.design = design
        self.layer_names = [layer.name for layer in design.layers]
        self.layer_ix = {n: i for i, n in enumerate(self.layer_names)}
        self.net_names: list[str] = [net.name for net in design.nets]
        self.net_ix: dict[str, int] = {n: i for i, n in enumerate(self.net_names)}
        self.core: list[BaseGeometry] = []
        self.radius: list[float] = []
        self.layer: list[int] = []
        self.net: list[int] = []  # -1 for obstacles
        self.kind: list[str] = []
        self.group: list[int] = []  # connectivity node (a path, a via, a pin, ...)
        self.label: list[str] = []  # obstacle label
        self.n_groups = 0
        self.pin_groups: dict[int, list[tuple[int, str]]] = {}  # net -> [(group, desc)]
        self.routed_nets: set[int] = set()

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

    def add(
        self,
        net: int,
        layer: int,
        core: BaseGeometry,
        radius: float,
        kind: str,
        group: int,
        label: str = "",
    ) -> None:
        self.core.append(core)
        self.radius.append(radius)
        self.layer.append(layer)
        self.net.append(net)
        self.kind.append(kind)
        self.group.append(group)
        self.label.append(label)
        if kind in (_WIRE, _VIA, _OTHER):
            self.routed_nets.add(net)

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
                     group: int | None = None) -> list[int]:
        """Polygons as they are; lines and points as wire spines of width wire_width."""
        r = self.design.rules.wire_width / 2.0
        groups = []
        for part in shapely.get_parts(geom):
            if part.is_empty:
                continue
            g = self.new_group() if group is None else group
            groups.append(g)
            if isinstance(part, Polygon):
                self.add(net, layer, part, 0.0, kind, g)
            elif isinstance(part, LineString):
                self.add_spine(net, layer, list(part.coords), r, kind, g)
            elif isinstance(part, Point):
                self.add(net, layer, part, r, kind, g)
            else:  # LinearRing etc.
                self.add(net, layer, part, 0.0, kind, g)
        return groups

    def add_design(self) -> None:
        """Pins (as copper of their net) and obstacles from the design."""
        d = self.design
        r = d.rules.wire_width / 2.0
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
                            self.add(ni, self.layer_ix[sl], box(*sr), 0.0, _PIN, g)
                elif pin.rect is not None:
                    self.add(ni, li, box(*pin.rect), 0.0, _PIN, g)
                else:
                    self.add(ni, li, Point(pin.at), r, _PIN, g)
                plist.append((g, desc))
        for k, ob in enumerate(d.obstacles):
            label = f"<obstacle {ob.path or f'obstacles[{k}]'}>"
            layers = range(len(d.layers)) if ob.layer is None else [self.layer_ix.get(ob.layer)]
            for li in layers:
                if li is None:
                    continue
                for part in shapely.get_parts(ob.polygon):
                    self.add(-1, li, part, 0.0, _OBST, -1, label)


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
    d = items.design
    spacing = d.rules.spacing
    limit = spacing - TOL
    x0, y0, x1, y1 = d.die
    uf = _UnionFind(items.n_groups)
    failed = set(failed_nets)

    core = np.array(items.core, dtype=object)
    radius = np.array(items.radius, dtype=float)
    layer = np.array(items.layer, dtype=int)
    net = np.array(items.net, dtype=int)
    kind = np.array(items.kind, dtype=object)
    group = np.array(items.group, dtype=int)
    routed = np.isin(kind, [_WIRE, _VIA, _OTHER])
    is_obst = kind == _OBST
    is_pin = kind == _PIN

    # (4) off-die: a convex die contains a piece iff it contains its real bounding box.
    if len(core):
        bounds = shapely.bounds(core)
        ext = bounds + np.stack([-radius, -radius, radius, radius], axis=1)
        out = routed & (
            (ext[:, 0] < x0 - TOL) | (ext[:, 1] < y0 - TOL)
            | (ext[:, 2] > x1 + TOL) | (ext[:, 3] > y1 + TOL)
        )
        seen_off: dict[tuple[int, int, int], int] = {}
        for i in np.flatnonzero(out):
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

    for li, lname in enumerate(items.layer_names):
        idx = np.flatnonzero(layer == li)
        if len(idx) < 2:
            continue
        cores = core[idx]
        rad = radius[idx]
        tree = shapely.STRtree(cores)
        qi, qj = tree.query(cores, predicate="dwithin", distance=max(limit, TOUCH) + rad + rad.max())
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
        relevant = diff & (routed[a] | routed[b]) & (dist < limit)
        for i, j, dd in zip(a[relevant], b[relevant], dist[relevant]):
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
            loc = _location(core[i], core[j])
            if not is_obst[j] and dd <= TOUCH:
                shorts.setdefault((ca, cb, lname), Short(ca, cb, lname, loc))
                continue
            key = (ca, cb, lname)
            dd = max(float(dd), 0.0)
            old = viol.get(key)
            if old is None or dd < old[0].distance:
                viol[key] = (Spacing(ca, cb, lname, dd, spacing), loc)

    report.shorts.extend(shorts.values())
    for key, (v, loc) in viol.items():
        if key in shorts:  # the short already says it
            continue
        report.spacing.append(v)
        report.spacing_locations.append(loc)

    # (3) opens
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
            report.opens.append(Open(name, detail))

    report.stats.update(
        nets=len(d.nets),
        pieces=int(routed.sum()),
        pins=int(is_pin.sum()),
        obstacle_pieces=int(is_obst.sum()),
    )
    return report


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

    Polygons are taken as they are; LineStrings and Points as wire spines of width
    ``rules.wire_width`` (round caps and joins). Copper of a net on one layer connects where it
    touches; layers connect only through ``vias[net]``, a list of ``(via_index, square)``
    (``square`` a polygon, or an (x, y) centre for a square of ``design.vias[i].size``), which
    is copper on both of the via's layers. Design pins and obstacles are added here.
    """
    report = report if report is not None else CheckReport()
    items = _Items(design)
    items.add_design()
    for name, per_layer in nets.items():
        ni = items.net_id(name)
        if name not in {n.name for n in design.nets}:
            report.malformed.append(Malformed(f"net {name!r}", "copper of a net not in the design"))
        for lname, geom in per_layer.items():
            li = items.layer_ix.get(lname)
            if li is None:
                report.malformed.append(Malformed(f"net {name!r}", f"copper on unknown layer {lname!r}"))
                continue
            items.add_geometry(ni, li, geom, _OTHER)
    for name, vlist in (vias or {}).items():
        ni = items.net_id(name)
        for vi, geom in vlist:
            _add_via(items, report, ni, int(vi), geom)
    return _check_items(items, report, failed_nets)


def _via_layers(design: Design, vi: int) -> tuple[int, int] | None:
    names = [layer.name for layer in design.layers]
    vd = design.vias[vi]
    if vd.lower in names and vd.upper in names:
        return names.index(vd.lower), names.index(vd.upper)
    if vi + 1 < len(names):
        return vi, vi + 1
    return None


def _add_via(items: _Items, report: CheckReport, ni: int, vi: int, geom) -> None:
    d = items.design
    if not 0 <= vi < len(d.vias):
        report.malformed.append(Malformed(f"via of net {items.net_names[ni]!r}", f"no via {vi}"))
        return
    if not isinstance(geom, BaseGeometry):
        x, y = geom
        h = d.vias[vi].size / 2.0
        geom = box(x - h, y - h, x + h, y + h)
    lays = _via_layers(d, vi)
    if lays is None:
        report.malformed.append(Malformed(f"via {d.vias[vi].name}", "its layers are not in the design"))
        return
    g = items.new_group()
    for li in lays:
        items.add_geometry(ni, li, geom, _VIA, group=g)


def _dbox(b) -> tuple[float, float, float, float]:
    return (float(b.left), float(b.bottom), float(b.right), float(b.top))


def check_gds(design: Design, gds_path, failed_nets: Iterable[str] = ()) -> CheckReport:
    """Read the routed GDS back with KLayout and check it against the design.

    ``failed_nets``: names of nets the router gave up on; they are not reported as opens
    (their pins still count as copper for shorts and spacing).
    """
    report = CheckReport()
    layout = db.Layout()
    layout.read(str(gds_path))
    if abs(layout.dbu - 0.001) > 1e-12:
        report.notes.append(f"dbu is {layout.dbu} um, expected 0.001 (coordinates read in um anyway)")
    top = layout.cell(design.name) if layout.has_cell(design.name) else None
    if top is None:
        tops = layout.top_cells()
        report.malformed.append(
            Malformed("top cell", f"no cell named {design.name!r} (found {[c.name for c in tops]})")
        )
        if len(tops) != 1:
            return report
        top = tops[0]

    items = _Items(design)
    items.add_design()
    design_nets = {n.name for n in design.nets}
    w = design.rules.wire_width

    roles: dict[tuple[int, int], tuple[str, int]] = {}
    for i, layer in enumerate(design.layers):
        L, D = layer.gds
        for role, key in (("wire", (L, D)), ("pin", (L, D + 1)), ("obstacle", (L, D + 2))):
            roles.setdefault(key, (role, i))
    for i, vd in enumerate(design.vias):
        if tuple(vd.gds) in roles:
            report.notes.append(f"via {vd.name} gds {vd.gds} collides with a layer's; read as {roles[tuple(vd.gds)][0]}")
        roles.setdefault(tuple(vd.gds), ("via", i))

    unknown_nets: set[str] = set()
    other_copper = 0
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
        if rname == "via":
            lname = f"via {design.vias[ri].name}"
        else:
            lname = design.layers[ri].name
        it = layout.begin_shapes(top.cell_index(), lidx)
        while not it.at_end():
            shape = it.shape()
            trans = it.dtrans()
            it.next()
            if shape.is_text():
                continue
            if not (shape.is_path() or shape.is_box() or shape.is_polygon() or shape.is_simple_polygon()):
                continue
            prop = shape.property(1)
            net = None if prop is None else str(prop)
            if rname == "pin":
                if net is None:
                    report.unknown.append(Unknown(f"{lname} pins", "pin", _dbox(shape.dbbox().transformed(trans))))
                continue
            if net is None:
                k = "wire" if shape.is_path() else ("via" if rname == "via" else ("box" if shape.is_box() else "polygon"))
                report.unknown.append(Unknown(lname, k, _dbox(shape.dbbox().transformed(trans))))
                continue
            if net not in design_nets and net not in unknown_nets:
                unknown_nets.add(net)
                report.malformed.append(Malformed(f"net {net!r}", "copper of a net not in the design"))
            ni = items.net_id(net)
            if rname == "via":
                vd = design.vias[ri]
                bb = shape.dbbox().transformed(trans)
                if not shape.is_box() or abs(bb.width() - vd.size) > TOL or abs(bb.height() - vd.size) > TOL:
                    report.malformed.append(Malformed(
                        f"via {vd.name} of net {net!r} at {_fmt_pt((bb.center().x, bb.center().y))}",
                        f"expected a {vd.size} um square box, got {bb.width():.4f} x {bb.height():.4f}"
                        + ("" if shape.is_box() else " non-box"),
                    ))
                if shape.is_box():
                    geom = box(*_dbox(bb))
                else:
                    geom = _dpolygon_to_shapely(shape.dpolygon.transformed(trans))
                _add_via(items, report, ni, ri, geom)
                continue
            if shape.is_path():
                dpath = shape.dpath.transformed(trans)
                pts = [(p.x, p.y) for p in dpath.each_point()]
                width = dpath.width
                if width < w - TOL:
                    report.width.append(Width(net, lname, width, w, pts[0] if pts else (0.0, 0.0)))
                elif width > w + TOL:
                    report.malformed.append(Malformed(
                        f"wire of net {net!r} on {lname} at {_fmt_pt(pts[0]) if pts else '?'}",
                        f"width {width:.4f} um, rules.wire_width is {w} um",
                    ))
                if dpath.round and pts:
                    g = items.add_spine(ni, ri, pts, width / 2.0, _WIRE)
                    if len(set(pts)) > 2:
                        # KLayout mitres the interior joins of a multi-point path: there its
                        # copper pokes out beyond the round-joined spine, so add the path's
                        # polygon around each interior point (its ends stay exact discs)
                        joins = shapely.union_all([Point(p).buffer(2.0 * width) for p in pts[1:-1]])
                        corner = _dpolygon_to_shapely(dpath.polygon()).intersection(joins)
                        if not corner.is_empty:
                            items.add_geometry(ni, ri, corner, _WIRE, g)
                else:
                    report.malformed.append(Malformed(
                        f"wire of net {net!r} on {lname} at {_fmt_pt(pts[0]) if pts else '?'}",
                        "path is not round-ended (checked as its exact polygon)",
                    ))
                    items.add_geometry(ni, ri, _dpolygon_to_shapely(dpath.polygon()), _WIRE)
            else:
                if shape.is_box():
                    geom = box(*_dbox(shape.dbbox().transformed(trans)))
                else:
                    geom = _dpolygon_to_shapely(shape.dpolygon.transformed(trans))
                other_copper += 1
                _check_width(report, net, lname, shape.polygon.transformed(it.trans()), layout.dbu, w)
                items.add_geometry(ni, ri, geom, _OTHER)
    if other_copper:
        report.notes.append(f"{other_copper} boxes/polygons on wire layers read as copper")
    return _check_items(items, report, failed_nets)


def _check_width(report: CheckReport, net: str, lname: str, poly, dbu: float, w: float) -> None:
    """Report where the polygon (integer, in dbu) is narrower than `w` (KLayout's width check)."""
    region = db.Region(poly)
    worst = None
    # projection metrics: only facing edges count, not the chamfered corners of a 45-degree end
    for ep in region.width_check(int(round((w - TOL) / dbu)), False, db.Metrics.Projection).each():
        if worst is None or ep.distance() < worst.distance():
            worst = ep
    if worst is not None:
        c = worst.bbox().center()
        report.width.append(Width(net, lname, worst.distance() * dbu, w, (c.x * dbu, c.y * dbu)))


def check_def(design: Design, def_path, lef_paths: Iterable, failed_nets: Iterable[str] = ()) -> CheckReport:
    """Read a routed DEF (with its LEF files) through KLayout's LEF/DEF reader and check it.

    Wires are the regular routing of the NETS section: the reader gives each piece as a path
    or polygon with the net name as property 1 and the ends the DEF asks for (flat at an
    extension of 0, half a width beyond the point by default, octagons on 45-degree pieces),
    so the checker takes their exact polygons. Net names are matched through the renaming a
    DEF needs (`_def_spelling`). Vias are instances of the
    reader's via cells (`VIA_<name>`); they carry no net name, so a via belongs to the net
    whose copper it touches (touching two nets is a short). Pins and obstacles come from the
    design, as for `check_gds`; special nets, cell geometry and IO pin shapes are not read.
    """
    report = CheckReport()
    opt = db.LoadLayoutOptions()
    cfg = opt.lefdef_config  # a copy: assign it back below
    cfg.read_lef_with_def = False
    cfg.lef_files = [str(Path(f).resolve()) for f in lef_paths]
    cfg.macro_resolution_mode = 1
    for flag in ("produce_special_routing", "produce_pins", "produce_lef_pins", "produce_obstructions",
                 "produce_blockages", "produce_labels", "produce_lef_labels", "produce_fills",
                 "produce_regions", "produce_placement_blockages"):
        setattr(cfg, flag, False)
    cfg.produce_routing = True
    cfg.produce_via_geometry = True
    prefix = cfg.via_cellname_prefix
    opt.lefdef_config = cfg
    layout = db.Layout()
    layout.read(str(def_path), opt)
    top = layout.top_cell()
    if top is None or not top.name:  # KLayout reads any text as an empty DEF
        raise RuntimeError("no DESIGN statement in it: not a DEF file")
    if top.name != design.name:
        report.malformed.append(Malformed("DESIGN", f"is {top.name!r}, the design is {design.name!r}"))

    items = _Items(design)
    items.add_design()
    design_nets = {n.name for n in design.nets}
    from_def: dict[str, str] = {}  # DEF cannot spell every name: the DEF spelling -> the design's
    for name in sorted(design_nets):
        spelt = _def_spelling(name)
        if spelt != name:
            if spelt in design_nets or spelt in from_def:
                report.malformed.append(Malformed(f"net {name!r}", f"its DEF spelling {spelt!r} is "
                                                  "another net's name: the DEF cannot tell them apart"))
            from_def.setdefault(spelt, name)
    unknown_nets: set[str] = set()
    w = design.rules.wire_width
    dbu = layout.dbu
    layer_of: dict[int, int] = {}
    for lidx in layout.layer_indexes():
        name = layout.get_info(lidx).name
        if name in items.layer_ix:
            layer_of[lidx] = items.layer_ix[name]
    for lidx, ri in layer_of.items():
        lname = design.layers[ri].name
        for shape in top.shapes(lidx).each():
            if shape.is_text() or not (shape.is_path() or shape.is_box() or shape.is_polygon()
                                       or shape.is_simple_polygon()):
                continue
            prop = shape.property(1)
            bb = _dbox(shape.dbbox())
            if prop is None:
                report.unknown.append(Unknown(lname, "wire" if shape.is_path() else "polygon", bb))
                continue
            net = from_def.get(str(prop), str(prop))
            if net not in design_nets and net not in unknown_nets:
                unknown_nets.add(net)
                report.malformed.append(Malformed(f"net {net!r}", "copper of a net not in the design"))
            ni = items.net_id(net)
            if shape.is_path() and shape.dpath.width < w - TOL:
                p0 = next(iter(shape.dpath.each_point()))
                report.width.append(Width(net, lname, shape.dpath.width, w, (p0.x, p0.y)))
            elif not shape.is_path():
                _check_width(report, net, lname, shape.polygon, dbu, w)
            items.add(ni, ri, _dpolygon_to_shapely(shape.dpolygon), 0.0, _WIRE, items.new_group())

    # vias: one group per instance, on every design layer its cell has metal on
    obstacles = []
    for li in range(len(design.layers)):
        shapes = [items.core[k] for k in range(len(items.core)) if items.layer[k] == li and items.kind[k] == _OBST]
        obstacles.append(shapely.union_all(shapes).buffer(TOL) if shapes else None)
    trees = {}
    for li in range(len(design.layers)):
        idx = [k for k in range(len(items.core)) if items.layer[k] == li and items.net[k] >= 0]
        trees[li] = (idx, shapely.STRtree([items.core[k] for k in idx]) if idx else None)
    for inst in top.each_inst():
        cell = inst.cell
        if not cell.name.startswith(prefix):
            continue
        trans = inst.dcplx_trans
        metal = []
        for lidx, ri in layer_of.items():
            for shape in cell.shapes(lidx).each():
                if shape.is_box() or shape.is_polygon() or shape.is_simple_polygon() or shape.is_path():
                    metal.append((ri, _dpolygon_to_shapely(shape.dpolygon.transformed(trans))))
        if not metal:
            continue
        nets: set[int] = set()
        for ri, geom in metal:
            idx, tree = trees[ri]
            if tree is None:
                continue
            for k in tree.query(geom, predicate="dwithin", distance=w):
                k = idx[int(k)]
                if shapely.distance(items.core[k], geom) - items.radius[k] <= TOUCH:
                    nets.add(items.net[k])
        bb = _dbox(inst.dbbox())
        if not nets:
            if all(obstacles[ri] is not None and obstacles[ri].covers(geom) for ri, geom in metal):
                continue  # part of an obstacle (a special net's via in an imported design)
            report.unknown.append(Unknown(f"via {cell.name[len(prefix):]}", "via", bb))
            continue
        g = items.new_group()
        ni = min(nets)  # touching several nets is a short, found below
        for ri, geom in metal:
            items.add(ni, ri, geom, 0.0, _VIA, g)
    return _check_items(items, report, failed_nets)


def _def_spelling(name: str) -> str:
    """How a net name appears in a DEF era-route writes (DEF has no quoting): whitespace, ';'
    and parentheses become '_', and a name starting with '-' or '*' gets a leading '_'."""
    out = "".join("_" if ch.isspace() or ch in ";()" else ch for ch in name)
    return "_" + out if (not out or out[0] in "-*") else out


def _dpolygon_to_shapely(poly) -> Polygon:
    hull = [(p.x, p.y) for p in poly.each_point_hull()]
    holes = [[(p.x, p.y) for p in poly.each_point_hole(h)] for h in range(poly.holes())]
    g = Polygon(hull, holes)
    return g if g.is_valid else g.buffer(0)
