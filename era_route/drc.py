"""A second, independent opinion: the design's rules run on KLayout's own DRC engine.

`era_route.check` rebuilds the copper with Shapely; this module does not use any of its
geometry. It reads the layout with KLayout (GDS / OASIS, or a DEF through KLayout's
LEF/DEF reader with a configuration of its own), flattens it, and runs the rules as
`klayout.db` operations, the ones a KLayout DRC deck (``.drc``, Ruby) is made of:
``Region.width_check`` / ``space_check`` / ``separation_check`` with Euclidean metrics,
booleans with property constraints (net-aware checks: copper carries its net as a user
property, so ``DifferentPropertiesConstraint`` keeps same-net notches out of spacing), and
``LayoutToNetlist`` for connectivity. The pip ``klayout`` package has no Ruby interpreter, so
a ``.drc`` script cannot run in batch from Python (``Macro.run`` has no ``drc-dsl``
interpreter); the same operations are made here from Python instead. What it shares with
`check`: the rules (`era_route.tech`, the design model) and the report types (`CheckReport`
and its rows), so the CLI prints both the same way.

Nets come from connectivity, not from the shapes alone: the design's pins are drawn into
the layout as labelled shapes ("pins labelled by net"), every shape that carries a net name
(GDS property 1, DEF net) gets a label, and ``LayoutToNetlist`` joins metal, pins and cuts
(each cut layer to the metal below and above). A connected cluster labelled with two nets is
a short; a net whose pins fall in two clusters is open; a cluster's copper (including a DEF
via, which carries no name) is its net's for every other rule.

Rules, each with its layer's own values (``tol`` = 1 dbu = 0.001 um):

* width: a path no narrower than the layer's width, a box by its shorter side, any polygon
  by KLayout's width check (projection metrics);
* spacing between different nets (the layer's spacing, and each spacing-table row for
  copper at least that row's width wide, found by opening the copper by the width), and to
  obstacles; pairs of design pins alone are not reported (the design's business);
* via enclosure: each cut inside its net's copper on both of its layers;
* cut spacing on each cut layer;
* off-die: routed copper outside the die;
* minimum area (``min_area``) and end-of-line spacing (``end_of_line``), as `check` defines
  them (pieces of merged same-net copper; line ends are short edges turning outward by
  90 degrees or more at both corners).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterable, Sequence

import klayout.db as db

from .check import (CheckReport, CutSpacing, Enclosure, EndOfLine, Malformed, MinArea, OffDie, Open, Short,
                    Spacing, Unknown, Width)
from .errors import CheckError
from .model import Design
from .tech import Tech

__all__ = ["klayout_check_gds", "klayout_check_def", "klayout_check"]

_PC = db.PropertyConstraint
_EUCLID = db.Metrics.Euclidian
_EOL_TURN = 89.99  # degrees


def klayout_check(design: Design, path, lef_paths: Sequence = (), failed_nets: Iterable[str] = (),
                  cell: str | None = None) -> CheckReport:
    """Check a routed GDS / OASIS (its single top cell, or `cell`), or a DEF (with
    `lef_paths`), with KLayout's engine."""
    if Path(path).suffix.lower() == ".def":
        return klayout_check_def(design, path, lef_paths, failed_nets)
    return klayout_check_gds(design, path, failed_nets, cell=cell)


def klayout_check_gds(design: Design, gds_path, failed_nets: Iterable[str] = (), cell: str | None = None) -> CheckReport:
    """Read a GDS written with era-route's layer conventions and check it with KLayout."""
    layout = db.Layout()
    layout.read(str(gds_path))
    report = CheckReport()
    top = _top(layout, cell)
    if top is None:
        return report
    tech = Tech.of(design)
    metal = [[_find(layout, ly.gds)] for ly in tech.layers]
    cuts = {j: [_find(layout, v.gds)] for j, v in enumerate(tech.vias) if v is not None}
    return _Engine(design, layout, top, metal, cuts, report, named_cuts=True).run(failed_nets)


def klayout_check_def(design: Design, def_path, lef_paths: Sequence, failed_nets: Iterable[str] = ()) -> CheckReport:
    """Read a routed DEF with its LEF through KLayout's LEF/DEF reader and check it."""
    opt = db.LoadLayoutOptions()
    cfg = opt.lefdef_config
    cfg.read_lef_with_def = False
    cfg.lef_files = [str(Path(f).resolve()) for f in lef_paths]
    cfg.macro_resolution_mode = 1
    for flag in ("produce_special_routing", "produce_pins", "produce_lef_pins", "produce_obstructions",
                 "produce_blockages", "produce_labels", "produce_lef_labels", "produce_fills",
                 "produce_regions", "produce_placement_blockages", "produce_cell_outlines"):
        if hasattr(cfg, flag):
            setattr(cfg, flag, False)
    cfg.produce_routing = True
    cfg.produce_via_geometry = True
    prefix = cfg.via_cellname_prefix
    opt.lefdef_config = cfg
    layout = db.Layout()
    layout.read(str(def_path), opt)
    report = CheckReport()
    top = layout.top_cell()
    if top is None or not top.name:
        raise RuntimeError("no DESIGN statement in it: not a DEF file")
    names = [ly.name for ly in design.layers]
    metal: list[list[int]] = [[] for _ in names]
    by_name: dict[str, list[int]] = {}
    for lidx in layout.layer_indexes():
        by_name.setdefault(layout.get_info(lidx).name, []).append(lidx)
    for i, n in enumerate(names):
        metal[i] = by_name.get(n, [])
    metal_of = {lidx: i for i, ls in enumerate(metal) for lidx in ls}
    cuts: dict[int, list[int]] = {}
    for cell in layout.each_cell():  # a via cell: metal on two adjacent layers, its cuts on others
        if not cell.name.startswith(prefix):
            continue
        used = [lidx for lidx in layout.layer_indexes() if not cell.shapes(lidx).is_empty()]
        lays = sorted({metal_of[x] for x in used if x in metal_of})
        if len(lays) == 2 and lays[1] == lays[0] + 1:
            for x in used:
                if x not in metal_of and x not in cuts.setdefault(lays[0], []):
                    cuts[lays[0]].append(x)
    return _Engine(design, layout, top, metal, cuts, report, named_cuts=False, def_names=True).run(failed_nets)


def _find(layout: db.Layout, gds: tuple[int, int]) -> int:
    found = layout.find_layer(gds[0], gds[1])
    return -1 if found is None else found


def _top(layout: db.Layout, cell: str | None):
    """The cell to check: `cell`, else the layout's single top cell (CheckError otherwise)."""
    if cell is not None:
        if not layout.has_cell(cell):
            raise CheckError("--cell", f"the layout has no cell named {cell!r}")
        return layout.cell(cell)
    tops = layout.top_cells()
    if len(tops) != 1:
        raise CheckError("--cell", f"the layout has {len(tops)} top cells "
                         f"({', '.join(sorted(c.name for c in tops)[:8])}): choose one with --cell")
    return tops[0]


def _plain(name: str) -> str:
    """A DEF name as era-route writes it (no whitespace, ';', '(' or ')'; no leading '-' or
    '*'), without escape backslashes."""
    out = "".join("_" if ch.isspace() or ch in ";()" else ch for ch in name)
    out = "_" + out if (not out or out[0] in "-*") else out
    return out.replace("\\", "")


def _inner(poly: db.Polygon) -> db.Point:
    """A point strictly inside the polygon."""
    if poly.is_box():
        return poly.bbox().center()
    best = max(poly.decompose_convex(), key=lambda p: p.area())
    pts = list(best.each_point())
    return db.Point(round(sum(p.x for p in pts) / len(pts)), round(sum(p.y for p in pts) / len(pts)))


def _key(e: db.Edge) -> tuple[int, int, int, int]:
    a, b = (e.p1.x, e.p1.y), (e.p2.x, e.p2.y)
    return a + b if a <= b else b + a


def _pair_key(ep) -> frozenset:
    return frozenset((_key(ep.first), _key(ep.second)))


class _Engine:
    """One layout, flattened, with the design's pins drawn in, through every rule."""

    def __init__(self, design: Design, layout: db.Layout, top, metal: list[list[int]], cuts: dict[int, list[int]],
                 report: CheckReport, named_cuts: bool, def_names: bool = False) -> None:
        self.design = design
        self.tech = Tech.of(design)
        self.layout = layout
        self.top = top
        self.dbu = layout.dbu
        self.report = report
        self.metal_src = metal
        self.cut_src = cuts
        self.named_cuts = named_cuts
        self.def_names = def_names
        self.net_names = [n.name for n in design.nets]
        self.net_ix = {n: i for i, n in enumerate(self.net_names)}
        self.lookup = dict(self.net_ix)
        if def_names:
            for n in sorted(self.net_ix):
                self.lookup.setdefault(_plain(n), self.net_ix[n])
        self.unknown_nets: set[str] = set()
        #: (kind, nets, layer) -> marker boxes (um) of every violating spot, not just the worst
        self.markers: dict[tuple, list[tuple[float, float, float, float]]] = {}
        report.markers = self.markers  # type: ignore[attr-defined]

    def d(self, um: float) -> int:
        return int(round(um / self.dbu))

    def um(self, v: float) -> float:
        return v * self.dbu

    def net_id(self, name: str) -> int:
        i = self.lookup.get(name)
        if i is None and self.def_names:
            i = self.lookup.get(_plain(name))
        if i is None:
            if name not in self.unknown_nets:
                self.unknown_nets.add(name)
                self.report.malformed.append(Malformed(f"net {name!r}", "copper of a net not in the design"))
            i = len(self.net_names)
            self.net_names.append(name)
            self.lookup[name] = i
        return i

    # ------------------------------------------------------------------ reading
    def run(self, failed_nets: Iterable[str]) -> CheckReport:
        ly, top, tech = self.layout, self.top, self.tech
        top.flatten(-1, True)
        n = len(tech.layers)
        self.M = [ly.layer() for _ in range(n)]  # routed copper of each design layer
        self.PN = [ly.layer() for _ in range(n)]  # the design's pins
        self.T = [ly.layer() for _ in range(n)]  # net labels
        self.C = {j: ly.layer() for j in self.cut_src}
        self.TC = {j: ly.layer() for j in self.cut_src}
        self.labels: list[tuple[str, int]] = []  # label text -> ("w", net) or ("p", pin)
        self._read_metal()
        self._read_cuts()
        self._draw_pins()
        self._extract()
        self._regions()
        for li in range(n):
            self._spacing(li)
            self._off_die(li)
            if tech.layers[li].min_area:
                self._min_area(li)
            if tech.layers[li].end_of_line:
                self._eol(li)
        for j in self.C:
            self._cuts(j)
        self._opens(set(failed_nets))
        self.report.stats.update(nets=len(self.design.nets), clusters=len(self.clusters))
        return self.report

    def _label(self, layer: int, where: db.Point, kind: str, ref: int) -> None:
        self.top.shapes(layer).insert(db.Text(f"{kind}{len(self.labels)}", db.Trans(where)))
        self.labels.append((kind, ref))

    def _read_metal(self) -> None:
        top = self.top
        for li, srcs in enumerate(self.metal_src):
            lname = self.tech.layers[li].name
            w = self.d(self.tech.layers[li].width)
            for src in srcs:
                if src < 0:
                    continue
                for shape in top.shapes(src).each():
                    if shape.is_text() or not (shape.is_path() or shape.is_box() or shape.is_polygon()
                                               or shape.is_simple_polygon()):
                        continue
                    poly = shape.polygon
                    top.shapes(self.M[li]).insert(poly)
                    prop = shape.property(1)
                    self._width(shape, poly, li, w, prop)
                    if prop is None:
                        if not self.def_names:
                            self.report.unknown.append(Unknown(lname, _kind(shape), self._bbox(poly.bbox())))
                        continue
                    self._label(self.T[li], _inner(poly), "w", self.net_id(str(prop)))

    def _width(self, shape, poly: db.Polygon, li: int, w: int, prop) -> None:
        net = "?" if prop is None else str(prop)
        if shape.is_path():
            got, at = shape.path_width, next(iter(shape.path.each_point()))
        elif shape.is_box():
            b = shape.box
            got, at = min(b.width(), b.height()), b.center()
        else:
            worst = None
            for ep in db.Region(poly).width_check(w - 1, False, db.Metrics.Projection).each():
                if worst is None or ep.distance() < worst.distance():
                    worst = ep
            if worst is None:
                return
            got, at = worst.distance(), worst.bbox().center()
        if got < w - 1:
            self.report.width.append(Width(net, self.tech.layers[li].name, self.um(got), self.tech.layers[li].width,
                                           (self.um(at.x), self.um(at.y))))

    def _read_cuts(self) -> None:
        for j, srcs in self.cut_src.items():
            vname = self.tech.via(j).name
            for src in srcs:
                if src < 0:
                    continue
                for shape in self.top.shapes(src).each():
                    if shape.is_text() or not (shape.is_box() or shape.is_polygon() or shape.is_simple_polygon()
                                               or shape.is_path()):
                        continue
                    poly = shape.polygon
                    self.top.shapes(self.C[j]).insert(poly)
                    if not self.named_cuts:
                        continue
                    prop = shape.property(1)
                    if prop is None:
                        self.report.unknown.append(Unknown(f"via {vname}", "via", self._bbox(poly.bbox())))
                        continue
                    self._label(self.TC[j], _inner(poly), "w", self.net_id(str(prop)))

    def _draw_pins(self) -> None:
        self.pins: list[tuple[int, str, int]] = []  # (net, description, layer) per pin
        self.pin_layer_ok: list[bool] = []
        names = {ly.name: i for i, ly in enumerate(self.design.layers)}
        for ni, net in enumerate(self.design.nets):
            for k, pin in enumerate(net.pins):
                desc = pin.path or f"{net.name}.pins[{k}]"
                li = names.get(pin.layer)
                pid = len(self.pins)
                self.pins.append((ni, desc, -1 if li is None else li))
                if li is None:
                    continue
                if pin.shapes:
                    polys = [(names[sl], db.Polygon(db.DPolygon(db.DBox(*sr)).to_itype(self.dbu)))
                             for sl, sr in pin.shapes if sl in names]
                elif pin.rect is not None:
                    polys = [(li, db.Polygon(db.DPolygon(db.DBox(*pin.rect)).to_itype(self.dbu)))]
                else:
                    r = self.tech.layers[li].width / 2.0
                    x, y = pin.at
                    polys = [(li, db.DPolygon.ellipse(db.DBox(x - r, y - r, x + r, y + r), 64).to_itype(self.dbu))]
                for pl, poly in polys:
                    self.top.shapes(self.PN[pl]).insert(poly)
                    self._label(self.T[pl], _inner(poly), "p", pid)

    # ------------------------------------------------------------------ connectivity
    def _extract(self) -> None:
        ly, top = self.layout, self.top
        l2n = db.LayoutToNetlist(db.RecursiveShapeIterator(ly, top, []))
        n = len(self.M)
        m = [l2n.make_layer(self.M[i], f"m{i}") for i in range(n)]
        pn = [l2n.make_layer(self.PN[i], f"p{i}") for i in range(n)]
        tx = [l2n.make_text_layer(self.T[i], f"t{i}") for i in range(n)]
        c = {j: l2n.make_layer(self.C[j], f"c{j}") for j in self.C}
        tc = {j: l2n.make_text_layer(self.TC[j], f"tc{j}") for j in self.C}
        for i in range(n):
            l2n.connect(m[i])
            l2n.connect(pn[i])
            l2n.connect(m[i], pn[i])
            l2n.connect(m[i], tx[i])
            l2n.connect(pn[i], tx[i])
        for j in self.C:
            l2n.connect(c[j])
            l2n.connect(c[j], tc[j])
            l2n.connect(m[j], c[j])
            if j + 1 < n:
                l2n.connect(c[j], m[j + 1])
        l2n.extract_netlist()
        self.l2n, self.lm, self.lc = l2n, m, c
        circuit = l2n.netlist().circuit_by_name(top.name)
        self.clusters = []  # (net object, names (net ids), pins)
        fresh = len(self.net_names) + 1
        self.cluster_id: list[int] = []
        self.pin_cluster: dict[int, int] = {}
        shorts: dict[tuple[str, str], Short] = {}
        self.shorted: set[int] = set()  # nets in a short: the short says it, other rules skip them
        for net in (circuit.each_net() if circuit is not None else []):
            ids: set[int] = set()
            pins: list[int] = []
            where: dict[int, tuple[str, db.Point]] = {}
            for i in range(n):
                for t in l2n.shapes_of_net(net, tx[i], True).each():
                    kind, ref = self.labels[int(t.string[1:])]
                    nid = ref if kind == "w" else self.pins[ref][0]
                    if kind == "p":
                        pins.append(ref)
                    ids.add(nid)
                    where.setdefault(nid, (self.tech.layers[i].name, t.position()))
            for j in self.C:
                for t in l2n.shapes_of_net(net, tc[j], True).each():
                    kind, ref = self.labels[int(t.string[1:])]
                    ids.add(ref)
                    where.setdefault(ref, (f"via {self.tech.via(j).name}", t.position()))
            k = len(self.clusters)
            for p in pins:
                self.pin_cluster[p] = k
            if len(ids) == 1:
                cid = next(iter(ids))
            else:
                cid = fresh
                fresh += 1
                names = sorted(self.net_names[x] for x in ids)
                for a in range(len(names)):
                    for b in range(a + 1, len(names)):
                        lname, pt = where[self.net_ix.get(names[b], self.lookup.get(names[b], -1))]
                        shorts.setdefault((names[a], names[b]), Short(names[a], names[b], lname,
                                                                      (self.um(pt.x), self.um(pt.y))))
            if len(ids) > 1:
                self.shorted |= ids
            self.clusters.append((net, ids, pins))
            self.cluster_id.append(cid)
        self.n_ids = fresh
        self.report.shorts.extend(shorts[k] for k in sorted(shorts))

    def _regions(self) -> None:
        """Per layer: routed copper R and all copper A (with the pins), property 1 = net id."""
        n = len(self.M)
        self.R = [db.Region() for _ in range(n)]
        self.P = [db.Region() for _ in range(n)]
        self.CR = {j: db.Region() for j in self.C}
        for k, (net, ids, _) in enumerate(self.clusters):
            cid = self.cluster_id[k]
            for i in range(n):
                for poly in self.l2n.shapes_of_net(net, self.lm[i], True).each():
                    self.R[i].insert(db.PolygonWithProperties(poly, {1: cid}))
            for j in self.C:
                for poly in self.l2n.shapes_of_net(net, self.lc[j], True).each():
                    self.CR[j].insert(db.PolygonWithProperties(poly, {1: cid}))
            if not ids and self.def_names:  # copper that touches no net (a stray via)
                box = None
                for i in range(n):
                    b = self.l2n.shapes_of_net(net, self.lm[i], True).bbox()
                    if not b.empty():
                        box = b if box is None else box + b
                if box is not None and not self._in_obstacles(net):
                    self.report.unknown.append(Unknown("via", "via", self._bbox(box)))
        # pins by design net (a pin belongs to its net whatever it touches)
        names = {ly.name: i for i, ly in enumerate(self.design.layers)}
        for ni, net in enumerate(self.design.nets):
            for pin in net.pins:
                li = names.get(pin.layer)
                if li is None:
                    continue
                for pl, poly in self._pin_polys(pin, li, names):
                    self.P[pl].insert(db.PolygonWithProperties(poly, {1: ni}))
        self.A = [self.R[i] + self.P[i] for i in range(n)]
        self.O = [db.Region() for _ in range(n)]
        self.obst_names: list[str] = []
        for k, ob in enumerate(self.design.obstacles):
            label = f"<obstacle {ob.path or f'obstacles[{k}]'}>"
            self.obst_names.append(label)
            layers = range(n) if ob.layer is None else [names[ob.layer]] if ob.layer in names else []
            for part in getattr(ob.polygon, "geoms", [ob.polygon]):
                hull = [db.DPoint(x, y) for x, y in list(part.exterior.coords)[:-1]]
                dp = db.DPolygon(hull)
                for hole in part.interiors:
                    dp.insert_hole([db.DPoint(x, y) for x, y in list(hole.coords)[:-1]])
                poly = dp.to_itype(self.dbu)
                for li in layers:
                    self.O[li].insert(db.PolygonWithProperties(poly, {1: k}))

    def _in_obstacles(self, net) -> bool:
        for i in range(len(self.M)):
            reg = self.l2n.shapes_of_net(net, self.lm[i], True)
            if not reg.is_empty() and not (reg - self._obstacle_region(i)).is_empty():
                return False
        return True

    def _obstacle_region(self, i: int) -> db.Region:
        names = {ly.name: k for k, ly in enumerate(self.design.layers)}
        reg = db.Region()
        for ob in self.design.obstacles:
            if ob.layer is None or names.get(ob.layer) == i:
                for part in getattr(ob.polygon, "geoms", [ob.polygon]):
                    reg.insert(db.DPolygon([db.DPoint(x, y) for x, y in list(part.exterior.coords)[:-1]])
                               .to_itype(self.dbu))
        return reg

    def _pin_polys(self, pin, li: int, names: dict[str, int]) -> list[tuple[int, db.Polygon]]:
        if pin.shapes:
            return [(names[sl], db.DPolygon(db.DBox(*sr)).to_itype(self.dbu)) for sl, sr in pin.shapes
                    if sl in names]
        if pin.rect is not None:
            return [(li, db.DPolygon(db.DBox(*pin.rect)).to_itype(self.dbu))]
        r = self.tech.layers[li].width / 2.0
        x, y = pin.at
        return [(li, db.DPolygon.ellipse(db.DBox(x - r, y - r, x + r, y + r), 64).to_itype(self.dbu))]

    # ------------------------------------------------------------------ rules
    def _name(self, nid: int) -> str | None:
        """The net of a property; None for copper of a short (reported as the short)."""
        if nid in self.shorted:
            return None
        return self.net_names[nid] if 0 <= nid < len(self.net_names) else None

    def _spacing(self, li: int) -> None:
        lt = self.tech.layers[li]
        dly = self.design.layers[li]
        base = float(self.design.rules.spacing if dly.spacing is None else dly.spacing)
        rows = [(0.0, base)]
        if lt.table is not None:
            for wi, row in zip(lt.table.widths, lt.table.spacings):
                if max(row) > base:
                    rows.append((wi, max(row)))
        R, A, O = self.R[li], self.A[li], self.O[li]
        routed = R.dup()
        routed.remove_properties()
        worst: dict[tuple[str, str], tuple[float, float, tuple[float, float]]] = {}

        def note(a: str, b: str, dist: float, req: float, ep) -> None:
            if b < a and not b.startswith("<"):
                a, b = b, a
            self.markers.setdefault(("spacing", frozenset((a, b)), lt.name), []).append(self._bbox(ep.bbox()))
            c = ep.bbox().center()
            old = worst.get((a, b))
            if old is None or dist - req < old[0] - old[1]:
                worst[(a, b)] = (dist, req, (round(self.um(c.x), 6), round(self.um(c.y), 6)))

        for wi, s in rows:
            d = self.d(s) - 1
            if wi > 0:
                h = self.d(wi / 2.0) - 1
                wide = A.sized(-h).sized(h) & A  # the copper at least wi wide (an opening)
                fw = wide.separation_check(A, d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                           db.Region.NoRectFilter, False, _PC.DifferentPropertiesConstraint)
                bw = A.separation_check(wide, d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                        db.Region.NoRectFilter, False, _PC.DifferentPropertiesConstraint)
                pairs = self._both(fw, bw)
            else:
                ep = A.space_check(d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                   db.Region.NoRectFilter, False, _PC.DifferentPropertiesConstraint)
                pairs = self._both(ep, ep)
            for (na, nb), ep in pairs:
                a, b = self._name(na), self._name(nb)
                if a is None or b is None or a == b:
                    continue
                if not self._touches(routed, ep):
                    continue
                note(a, b, self.um(ep.distance()), s, ep)
            # to obstacles: routed copper, the rule of the wider of the two
            if O.is_empty():
                continue
            if wi > 0:
                h = self.d(wi / 2.0) - 1
                wide_r = R.sized(-h).sized(h) & R
                wide_o = O.sized(-h).sized(h) & O
                cands = [(wide_r, O), (R, wide_o)]
            else:
                cands = [(R, O)]
            for x, y in cands:
                f = x.separation_check(y, d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                       db.Region.NoRectFilter, False, _PC.NoPropertyConstraint)
                b = y.separation_check(x, d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                       db.Region.NoRectFilter, False, _PC.NoPropertyConstraint)
                for (na, ok), ep in self._both(f, b):
                    a = self._name(na)
                    if a is not None:
                        note(a, self.obst_names[ok], self.um(ep.distance()), s, ep)
                if wi == 0:  # copper on an obstacle
                    for piece in x.and_(y, _PC.NoPropertyConstraint).each():
                        a = self._name(_prop(piece))
                        for ob in y.interacting(db.Region(piece)).each():
                            if a is not None:
                                c = piece.bbox().center()
                                note(a, self.obst_names[_prop(ob)], 0.0, s, db.EdgePair(db.Edge(c, c), db.Edge(c, c)))
        shorted = {(s.net_a, s.net_b) for s in self.report.shorts if s.layer == lt.name}
        for (a, b) in sorted(worst):
            if (a, b) in shorted:
                continue
            dist, req, loc = worst[(a, b)]
            self.report.spacing.append(Spacing(a, b, lt.name, round(dist, 6), req))
            self.report.spacing_locations.append(loc)

    def _both(self, fwd, bwd):
        """Edge pairs with the net of both sides: `fwd` carries the first shape's property,
        `bwd` (the same check the other way round) the second's. A space check (`fwd is
        bwd`) reports each pair once from each side."""
        props: dict[frozenset, list[int]] = {}
        for ep in bwd.each():
            props.setdefault(_pair_key(ep), []).append(_prop(ep))
        out = []
        for ep in fwd.each():
            mine = _prop(ep)
            got = props.get(_pair_key(ep), [])
            if fwd is bwd:
                theirs = [g for g in got if g != mine]
                if theirs:
                    out.append(((mine, theirs[0]), ep))
            elif got:
                out.append(((mine, got[0]), ep))
        return out

    def _touches(self, routed: db.Region, ep) -> bool:
        """Whether either edge of the pair lies on routed copper (else: pins alone)."""
        e = db.Edges([ep.first, ep.second])
        return not e.interacting(routed).is_empty()

    def _off_die(self, li: int) -> None:
        x0, y0, x1, y1 = self.design.die
        die = db.Region(db.DBox(x0, y0, x1, y1).to_itype(self.dbu).enlarged(1, 1))
        out = self.R[li].not_(die, _PC.NoPropertyConstraint)
        boxes: dict[str, db.Box] = {}
        for poly in out.each():
            name = self._name(_prop(poly))
            if name is None:
                continue
            full = [p for p in self.R[li].interacting(db.Region(poly)).each() if _prop(p) == _prop(poly)]
            bb = db.Region([db.Polygon(p) for p in full]).bbox()
            boxes[name] = boxes[name] + bb if name in boxes else bb
        for name in sorted(boxes):
            self.report.off_die.append(OffDie(name, self.tech.layers[li].name, self._bbox(boxes[name])))

    def _cuts(self, j: int) -> None:
        v = self.tech.via(j)
        cuts = self.CR[j]
        shrunk = cuts.sized(-1)
        for side, li in (("bottom", v.lower), ("top", v.upper)):
            if li >= len(self.A):
                continue
            bare = shrunk.not_(self.A[li], _PC.SamePropertiesConstraint)
            seen = set()
            for poly in bare.each():
                name = self._name(_prop(poly))
                if name is None:
                    continue
                c = poly.bbox().center()
                loc = (round(self.um(c.x), 6), round(self.um(c.y), 6))
                if (name, loc) in seen:
                    continue
                seen.add((name, loc))
                self.report.enclosure.append(Enclosure(name, v.name, self.tech.layers[li].name, loc))
        if v.cut_spacing <= 0:
            return
        d = self.d(v.cut_spacing) - 1
        ep = cuts.space_check(d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                              db.Region.NoRectFilter, False, _PC.NoPropertyConstraint)
        worst: dict[tuple[str, str], CutSpacing] = {}
        for (na, nb), e in self._both(ep, ep):
            a, b = self._name(na), self._name(nb)
            if a is None or b is None:
                continue
            if b < a:
                a, b = b, a
            dist = self.um(e.distance())
            c = e.bbox().center()
            if (a, b) not in worst or dist < worst[(a, b)].distance:
                worst[(a, b)] = CutSpacing(a, b, v.name, round(dist, 6), float(v.cut_spacing),
                                           (round(self.um(c.x), 6), round(self.um(c.y), 6)))
        self.report.cut_spacing.extend(worst[k] for k in sorted(worst))

    def _min_area(self, li: int) -> None:
        lt = self.tech.layers[li]
        need = lt.min_area / (self.dbu * self.dbu)
        routed = self.R[li].dup()
        routed.remove_properties()
        merged = self.A[li].merged()
        for poly in merged.each():
            if poly.area() >= need - 1.0:
                continue
            if db.Region(poly).interacting(routed).is_empty():
                continue
            name = self._name(_prop(poly))
            if name is None:
                continue
            p = _inner(poly)
            self.report.min_area.append(MinArea(name, lt.name, round(poly.area() * self.dbu * self.dbu, 6),
                                                float(lt.min_area), (self.um(p.x), self.um(p.y))))

    def _eol(self, li: int) -> None:
        lt = self.tech.layers[li]
        rule = lt.end_of_line
        w, depth, within = self.d(rule.width), self.d(rule.spacing) - 1, self.d(rule.within)
        routed = self.R[li].dup()
        routed.remove_properties()
        fronts: list[tuple[int, bool, db.Edge, db.Polygon]] = []
        for poly in self.A[li].merged().each():
            wired = not db.Region(poly).interacting(routed).is_empty()
            for e in _line_end_edges(poly, w):
                front = db.Edges([e]).extended(within, within, depth, 0, False)
                for fp in front.each():
                    fronts.append((_prop(poly), wired, e, db.Polygon(fp)))
        worst: dict[tuple[str, str], EndOfLine] = {}
        owner_name = self._name
        for owner, wired, e, fp in fronts:
            fr = db.Region(fp)
            hit_copper = self.A[li].and_(fr, _PC.NoPropertyConstraint)
            cands = []
            for h in hit_copper.each():
                other = _prop(h)
                if other == owner or h.area() <= 0:
                    continue
                if not wired and db.Region(h).interacting(routed).is_empty():
                    continue
                cands.append((owner_name(other), h))
            if wired:
                for h in self.O[li].and_(fr, _PC.NoPropertyConstraint).each():
                    if h.area() > 0:
                        cands.append((self.obst_names[_prop(h)], h))
            a = owner_name(owner)
            if a is None:
                continue
            for b, h in cands:
                if b is None:
                    continue
                dist = min(_edge_dist(e, q) for q in h.each_point_hull())
                c = e.bbox().center()
                loc = (round(self.um(c.x), 6), round(self.um(c.y), 6))
                k = (a, b)
                if k not in worst or self.um(dist) < worst[k].distance:
                    worst[k] = EndOfLine(a, b, lt.name, round(self.um(dist), 6), float(rule.spacing), loc)
        self.report.end_of_line.extend(worst[k] for k in sorted(worst))

    def _opens(self, failed: set[str]) -> None:
        for ni, net in enumerate(self.design.nets):
            if net.name in failed or len(net.pins) < 2:
                continue
            mine = [p for p, (n, _, _) in enumerate(self.pins) if n == ni]
            bad = [self.pins[p][1] for p in mine if self.pins[p][2] < 0]
            if bad:
                self.report.opens.append(Open(net.name, f"pin(s) on a layer not in the design: {bad}"))
                continue
            groups: dict[int, list[str]] = {}
            for p in mine:
                groups.setdefault(self.pin_cluster.get(p, -1 - p), []).append(self.pins[p][1])
            if len(groups) > 1:
                parts = sorted(groups.values(), key=len, reverse=True)
                self.report.opens.append(Open(net.name, f"pins in {len(parts)} unconnected groups: " + "; ".join(
                    "[" + ", ".join(p) + "]" for p in parts)))

    def _bbox(self, b: db.Box) -> tuple[float, float, float, float]:
        return (self.um(b.left), self.um(b.bottom), self.um(b.right), self.um(b.top))


def _kind(shape) -> str:
    return "wire" if shape.is_path() else ("box" if shape.is_box() else "polygon")


def _prop(obj) -> int:
    props = obj.properties() if hasattr(obj, "properties") else {}
    v = props.get(1, -1)
    return int(v) if v is not None else -1


def _edge_dist(e: db.Edge, p: db.Point) -> float:
    return e.euclidian_distance(p) if hasattr(e, "euclidian_distance") else e.distance_abs(p)


def _line_end_edges(poly: db.Polygon, max_len: int) -> list[db.Edge]:
    """Edges shorter than `max_len` turning outward by >= 90 degrees at both corners."""
    out = []
    for contour in range(poly.holes() + 1):
        pts = list(poly.each_point_hull()) if contour == 0 else list(poly.each_point_hole(contour - 1))
        n = len(pts)
        if n < 3:
            continue
        # KLayout: hulls run clockwise, holes counter-clockwise: the interior is on the right
        def turn(a, b, c) -> float:
            d1x, d1y, d2x, d2y = b.x - a.x, b.y - a.y, c.x - b.x, c.y - b.y
            return -math.degrees(math.atan2(d1x * d2y - d1y * d2x, d1x * d2x + d1y * d2y))
        for i in range(n):
            a, b = pts[i], pts[(i + 1) % n]
            ln = a.distance(b)
            if not (0 < ln < max_len):
                continue
            if turn(pts[i - 1], a, b) >= _EOL_TURN and turn(a, b, pts[(i + 2) % n]) >= _EOL_TURN:
                out.append(db.Edge(a, b))
    return out
