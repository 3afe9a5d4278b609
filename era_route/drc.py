"""A second, independent opinion: the design's rules run on KLayout's own DRC engine.

`era_route.check` rebuilds the copper with Shapely; this module does not use any of its
geometry. It reads the layout with KLayout (GDS / OASIS, or a DEF through KLayout's
LEF/DEF reader with a configuration of its own), draws it flat into a layout of its own, and
runs the rules as
`klayout.db` operations, the ones a KLayout DRC deck (``.drc``, Ruby) is made of:
``Region.width_check`` / ``space_check`` / ``separation_check`` with Euclidean metrics,
booleans with property constraints (net-aware checks: copper carries its net as a user
property, so ``DifferentPropertiesConstraint`` keeps same-net notches out of spacing), and
``LayoutToNetlist`` for connectivity. The pip ``klayout`` package has no Ruby interpreter, so
a ``.drc`` script cannot run in batch from Python (``Macro.run`` has no ``drc-dsl``
interpreter); the same operations are made here from Python instead. What it shares with
`check`: the rules (`era_route.tech`, the design model) and the report types (`CheckReport`
and its rows), so the CLI prints both the same way.

Reading: a GDS / OASIS is read in its single top cell (or `cell`), each shape with the net
of its GDS property 1 or of the nearest instance above it that has one (via cells), paths of
any end style as their exact polygons, any dbu. A DEF is read through KLayout's LEF/DEF
reader with the NETS routing and the SPECIALNETS routing of the design's signal nets (other
special nets are the design's obstacles); a via belongs to the net whose routing statement
places it, read from the DEF text with this module's own parser (`_def_via_owners`), also
when it stands alone at one point; names that end in a backslash are replaced in a
temporary copy first (`_def_placeholders`).

Nets come from connectivity, not from the shapes alone: the design's pins are drawn into
the layout as labelled shapes ("pins labelled by net"), every shape that carries a net name
gets a label, and ``LayoutToNetlist`` joins metal, pins and cuts (each cut layer to the metal
below and above). A net whose pins fall in two clusters is open; a cluster labelled with
several nets holds shorts, the pairs of them whose copper touches there; a cluster's copper
(including a DEF via the text does not place) is its net's for every other rule. A net in
such a short is judged open or not on a second ``LayoutToNetlist`` pass of its own copper
alone: pins joined only through the other net's copper are not connected.

Rules, each with its layer's own values (``tol`` = 0.001 um, at least 1 dbu):

* width: a path no narrower than the layer's width, a box by its shorter side, any polygon
  by KLayout's width check (projection metrics);
* spacing between different nets (the layer's spacing, and each spacing-table row for
  the part of the copper at least that row's width wide, found by opening each net's merged
  copper by the width), and to obstacles (the nets' merged copper opened the same way,
  where it reaches beyond the net's pins, and the obstacles, each on its own); pairs of
  design pins alone are not reported (the design's business);
* via enclosure: each cut inside its net's copper on both of its layers;
* cut spacing on each cut layer;
* off-die: routed copper outside the die, except a piece whose spine (a wire), origin (a
  via) or self lies, where off the die, in its own net's pin across the die edge;
* minimum area (``min_area``) and end-of-line spacing (``end_of_line``), as `check` defines
  them (pieces of merged same-net copper; line ends are short edges turning outward by
  90 degrees or more at both corners).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Iterable, NamedTuple, Sequence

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
_EOL_ON_ROUTED = 1e-3  # um: a line end whose midpoint is this close to routed copper is the router's
TOL = 0.001  # um: the checks' tolerance (the GDS grid); at least 1 dbu
AREA_TOL = 1e-6  # um^2


def klayout_check(design: Design, path, lef_paths: Sequence = (), failed_nets: Iterable[str] = (),
                  cell: str | None = None) -> CheckReport:
    """Check a routed GDS / OASIS (its single top cell, or `cell`), or a DEF (with
    `lef_paths`), with KLayout's engine."""
    if Path(path).suffix.lower() == ".def":
        return klayout_check_def(design, path, lef_paths, failed_nets)
    return klayout_check_gds(design, path, failed_nets, cell=cell)


class _Piece(NamedTuple):
    """One shape of routed copper (or a cut), flat, in the engine's dbu."""

    poly: db.Polygon
    net: str | None  # as the layout names it; None: unnamed (a DEF via the text does not place)
    kind: str  # "wire", "box", "polygon", "via"
    anchor: db.Edges | db.Point | None = None  # where it is attached (spine, via origin); None: itself
    via: int = -1  # the via instance it is part of
    round_path: db.Path | None = None  # a round-ended path: its ends are made exact in the engine


class _Read:
    """What a reader hands the engine: pieces of copper per design layer, cuts per via pair,
    the names of the via instances, and what it already found (unnamed shapes, width)."""

    def __init__(self, design: Design, dbu: float, def_names: bool) -> None:
        self.dbu = dbu
        self.tech = Tech.of(design)
        self.metal: list[list[_Piece]] = [[] for _ in design.layers]
        self.cuts: dict[int, list[_Piece]] = {j: [] for j, v in enumerate(self.tech.vias) if v is not None}
        self.via_names: list[str] = []
        self.def_names = def_names
        self.report = CheckReport()
        self.tol = max(1, int(round(TOL / dbu)))
        self.narrow: list[tuple[int, _Piece]] = []  # boxes and polygons narrower alone: `settle_widths`

    def add_metal(self, li: int, piece: _Piece, path_width: int | None = None) -> None:
        """A piece of copper on design layer `li`, its width checked by the shape it is: a
        path by its width; a box or polygon narrower than the layer's width alone is judged
        on its net's merged copper once all is read (`settle_widths`)."""
        self.metal[li].append(piece)
        lt = self.tech.layers[li]
        w = int(round(lt.width / self.dbu))
        if path_width is not None:
            if path_width < w - self.tol:
                at = piece.anchor.bbox().p1 if isinstance(piece.anchor, db.Edges) else piece.poly.bbox().center()
                self._narrow(li, piece.net, path_width, at)
        elif _width_fault(db.Region(piece.poly), w - self.tol) is not None:
            self.narrow.append((li, piece))

    def settle_widths(self) -> None:
        """The boxes and polygons narrower than their layer's width alone, judged on their
        net's merged copper on the layer: a piece of a wire (a DEF segment shorter than its
        width, read as a box; a LEF via's pad under a wider wire) is as wide as the copper
        it is part of. Reported where the merged copper is still narrow at the piece."""
        wanted = {(li, piece.net) for li, piece in self.narrow}
        polys: dict[tuple[int, str | None], list[db.Polygon]] = {}
        for li in sorted({li for li, _ in wanted}):
            for pc in self.metal[li]:
                if (li, pc.net) in wanted:
                    polys.setdefault((li, pc.net), []).append(pc.poly)
        merged: dict[tuple[int, str | None], db.Region] = {}
        for li, piece in self.narrow:
            lt = self.tech.layers[li]
            key = (li, piece.net)
            if key not in merged:
                merged[key] = db.Region(polys[key])
            near = db.Region(piece.poly.bbox().enlarged(self.tol, self.tol))
            worst = _width_fault(merged[key], int(round(lt.width / self.dbu)) - self.tol, near)
            if worst is not None:
                self._narrow(li, piece.net, worst.distance(), worst.bbox().center())
        self.narrow = []

    def _narrow(self, li: int, net: str | None, got: int, at: db.Point) -> None:
        lt = self.tech.layers[li]
        self.report.width.append(Width(net or "?", lt.name, got * self.dbu, lt.width,
                                       (at.x * self.dbu, at.y * self.dbu)))

    def unknown(self, layer: str, kind: str, box: db.Box) -> None:
        d = self.dbu
        self.report.unknown.append(Unknown(layer, kind, (box.left * d, box.bottom * d, box.right * d, box.top * d)))


def klayout_check_gds(design: Design, gds_path, failed_nets: Iterable[str] = (), cell: str | None = None) -> CheckReport:
    """Read a routed GDS / OASIS drawn on the design's layers (copper named by GDS property 1
    on the shape or on an instance above it) and check it with KLayout."""
    layout = db.Layout()
    layout.read(str(gds_path))
    top = _top(layout, cell)
    rd = _Read(design, layout.dbu, def_names=False)
    tech = rd.tech
    roles: dict[tuple[int, int], tuple[str, int]] = {}
    for i, lt in enumerate(tech.layers):
        L, D = lt.gds
        for role, key in (("metal", (L, D)), ("pin", (L, D + 1)), ("obstacle", (L, D + 2))):
            roles.setdefault(key, (role, i))
    for j, v in enumerate(tech.vias):
        if v is not None:
            roles.setdefault(tuple(v.gds), ("cut", j))
    # a box the size of a via's metal on its layer is that via's, attached at the via's origin
    via_box: dict[tuple[int, tuple[int, int]], tuple[int, int]] = {}
    for v in tech.vias:
        if v is None:
            continue
        for li, r in ((v.lower, v.bottom), (v.upper, v.top)):
            b = db.DBox(*r).to_itype(layout.dbu)
            via_box.setdefault((li, (b.width(), b.height())), (b.left, b.bottom))
    for lidx in layout.layer_indexes():
        info = layout.get_info(lidx)
        role = roles.get((info.layer, info.datatype))
        if role is None or role[0] == "obstacle":
            continue
        kind, k = role
        it = db.RecursiveShapeIterator(layout, top, lidx)
        while not it.at_end():
            shape, trans = it.shape(), it.trans()
            net = shape.property(1)
            for el in reversed(it.path()):  # a via cell's shapes take the net of its instance
                if net is not None:
                    break
                net = el.inst().property(1)
            it.next()
            if shape.is_text() or not (shape.is_path() or shape.is_box() or shape.is_polygon()
                                       or shape.is_simple_polygon()):
                continue
            poly = shape.polygon.transformed(trans)
            net = None if net is None else str(net)
            if kind == "pin":
                if net is None:
                    rd.unknown(f"{tech.layers[k].name} pins", "pin", poly.bbox())
                continue
            if kind == "cut":
                if net is None:
                    rd.unknown(f"via {tech.via(k).name}", "via", poly.bbox())
                rd.cuts[k].append(_Piece(poly, net, "cut"))
                continue
            if net is None:
                rd.unknown(tech.layers[k].name, _kind(shape), poly.bbox())
            if shape.is_path():
                path = shape.path.transformed(trans)
                rd.add_metal(k, _Piece(poly, net, "wire", _spine(path), round_path=path if path.round else None),
                             path_width=path.width)
            elif shape.is_box() and trans.is_ortho():
                b = poly.bbox()
                off = via_box.get((k, (b.width(), b.height())))
                origin = None if off is None else db.Point(b.left - off[0], b.bottom - off[1])
                rd.add_metal(k, _Piece(poly, net, "box", origin))
            else:
                rd.add_metal(k, _Piece(poly, net, "polygon"))
    engine = _Engine(design, rd)
    engine.report.cell = top.name
    return engine.run(failed_nets)


def _spine(path: db.Path) -> db.Edges | db.Point:
    pts = list(path.each_point())
    if len({(p.x, p.y) for p in pts}) < 2:
        return pts[0]
    return db.Edges([db.Edge(a, b) for a, b in zip(pts, pts[1:]) if a != b])


def klayout_check_def(design: Design, def_path, lef_paths: Sequence, failed_nets: Iterable[str] = ()) -> CheckReport:
    """Read a routed DEF with its LEF through KLayout's LEF/DEF reader and check it.

    Copper: the NETS routing, and the SPECIALNETS routing of the design's signal nets (the
    special wiring of other nets, power, is the design's obstacles). A via belongs to the net
    whose routing statement places it, read from the DEF text by this module's own parser
    (also a via alone at one point); one the text does not place takes the net of the copper
    it connects to. Names that end in a backslash, which KLayout's reader cannot take, are
    replaced in a temporary copy and mapped back."""
    import tempfile

    with open(def_path, encoding="utf-8", errors="surrogateescape", newline="") as fh:
        text = fh.read()
    text, back = _def_placeholders(text)
    units, owners, special = _def_via_owners(text)
    opt = db.LoadLayoutOptions()
    cfg = opt.lefdef_config
    cfg.read_lef_with_def = False
    cfg.lef_files = [str(Path(f).resolve()) for f in lef_paths]
    cfg.macro_resolution_mode = 1
    cfg.dbu = 1.0 / units
    for flag in ("produce_lef_pins", "produce_obstructions", "produce_blockages", "produce_lef_labels",
                 "produce_fills", "produce_regions", "produce_placement_blockages"):
        if hasattr(cfg, flag):
            setattr(cfg, flag, False)
    cfg.produce_pins = cfg.produce_labels = True  # on layers of their own (not read), else KLayout warns
    cfg.produce_routing = cfg.produce_special_routing = cfg.produce_via_geometry = True
    prefix = cfg.via_cellname_prefix
    opt.lefdef_config = cfg
    layout = db.Layout()
    if back:
        with tempfile.TemporaryDirectory(prefix="era-route-drc-") as tmp:
            copy = Path(tmp) / "routed.def"
            copy.write_text(text, encoding="utf-8", errors="surrogateescape")
            layout.read(str(copy), opt)
    else:
        layout.read(str(def_path), opt)
    top = layout.top_cell()
    if top is None or not top.name:
        raise RuntimeError("no DESIGN statement in it: not a DEF file")
    if layout.dbu > 0.001 + 1e-12 and round(layout.dbu * 1000) == layout.dbu * 1000:
        factor = int(round(layout.dbu * 1000))  # to 1 nm, where the checks' tolerance is
        layout.scale_and_snap(top, 1, factor, 1)
        layout.dbu = 0.001
    rd = _Read(design, layout.dbu, def_names=True)
    tech = rd.tech
    lookup = _def_lookup(design)

    def design_name(raw: str) -> str | None:
        raw = back.get(raw, raw)
        return lookup.get(raw, lookup.get(_plain(raw)))

    def net_of(raw: str) -> str:
        raw = back.get(raw, raw)
        return design_name(raw) or raw

    power = {n for n in (back.get(s, s) for s in special) if design_name(n) is None}
    top_name = back.get(top.name, top.name)
    if _plain(top_name) != _plain(design.name):
        rd.report.malformed.append(Malformed("DESIGN", f"is {top_name!r}, the design is {design.name!r}"))
    layer_ix = {lt.name: i for i, lt in enumerate(tech.layers)}
    metal_of = {lidx: layer_ix[layout.get_info(lidx).name] for lidx in layout.layer_indexes()
                if layout.get_info(lidx).name in layer_ix}
    for lidx, li in metal_of.items():
        for shape in top.shapes(lidx).each():
            if shape.is_text() or not (shape.is_path() or shape.is_box() or shape.is_polygon()
                                       or shape.is_simple_polygon()):
                continue
            prop = shape.property(1)
            poly = shape.polygon
            if prop is None:
                rd.unknown(tech.layers[li].name, _kind(shape), poly.bbox())
                continue
            if back.get(str(prop), str(prop)) in power:
                continue
            if poly.area() == 0:  # a zero-length special wire without extension: no copper
                continue
            net = net_of(str(prop))
            if shape.is_path():
                rd.add_metal(li, _Piece(poly, net, "wire", _spine(shape.path)), path_width=shape.path_width)
            else:
                rd.add_metal(li, _Piece(poly, net, "polygon"))
    owner_left = {k: list(v) for k, v in owners.items()}
    for inst in top.each_inst():
        cell = inst.cell
        if not cell.name.startswith(prefix):
            continue
        vname = cell.name[len(prefix):]
        metal, cuts = [], []
        for lidx in layout.layer_indexes():
            for shape in cell.shapes(lidx).each():
                if shape.is_text() or not (shape.is_box() or shape.is_polygon() or shape.is_simple_polygon()
                                           or shape.is_path()):
                    continue
                (metal if lidx in metal_of else cuts).append((metal_of.get(lidx), shape.polygon))
        lays = sorted({li for li, _ in metal})
        pair = lays[0] if len(lays) == 2 and lays[1] == lays[0] + 1 and lays[0] in rd.cuts else None
        for trans in _placements(inst):
            x, y = trans.disp.x * layout.dbu, trans.disp.y * layout.dbu
            got = owner_left.get((vname, int(round(x * units)), int(round(y * units))))
            raw = got.pop(0) if got else None
            if raw is not None and back.get(raw, raw) in power:
                continue  # a power net's via: part of the design's obstacles
            net = None if raw is None else net_of(raw)
            vid = len(rd.via_names)
            rd.via_names.append(vname)
            origin = db.Point(trans.disp.x, trans.disp.y)
            for li, poly in metal:
                rd.add_metal(li, _Piece(poly.transformed(trans), net, "via", origin, vid))
            if pair is not None:
                for _, poly in cuts:
                    rd.cuts[pair].append(_Piece(poly.transformed(trans), net, "via", origin, vid))
    engine = _Engine(design, rd)
    engine.report.cell = top_name
    return engine.run(failed_nets)


def _placements(inst) -> list:
    """Every placement of an instance (each element of an array), as ICplxTrans."""
    t = inst.cplx_trans
    if not inst.is_regular_array():
        return [t]
    return [db.ICplxTrans(inst.a * i + inst.b * k) * t for i in range(max(inst.na, 1)) for k in range(max(inst.nb, 1))]


def _def_lookup(design: Design) -> dict[str, str]:
    """DEF spellings of the design's net names -> the names (DEF cannot spell every name,
    and may or may not escape '[', ']', '/' ... with a backslash)."""
    out: dict[str, str] = {}
    for n in sorted(n.name for n in design.nets):
        out.setdefault(n, n)
    for n in sorted(n.name for n in design.nets):
        out.setdefault(_plain(n), n)
    return out


def _def_placeholders(text: str) -> tuple[str, dict[str, str]]:
    """Replace every token that ends in an odd number of backslashes (qflow's escaped Verilog
    names, ``\\foo.bar$buf0\\``: KLayout's reader takes the backslash as escaping the white
    space after it) by a fresh name: (new text, {fresh name: token})."""
    tokens = text.split()
    bad = sorted({t for t in tokens if (len(t) - len(t.rstrip("\\"))) % 2 == 1})
    if not bad:
        return text, {}
    stem, k = "era_drc_name_", 0
    while stem in text:
        stem, k = f"era_drc{k}_name_", k + 1
    fresh = {t: f"{stem}{i}" for i, t in enumerate(bad)}
    parts = re.split(r"(\s+)", text)
    return "".join(fresh.get(p, p) for p in parts), {v: t for t, v in fresh.items()}


_ROUTING = {"ROUTED", "FIXED", "COVER", "NOSHIELD"}
_ORIENTS = {"N", "S", "E", "W", "FN", "FS", "FE", "FW"}


def _def_section(text: str, name: str) -> list[list[str]]:
    """The statements (token lists, without ';') of a DEF section, comments dropped."""
    m = re.search(rf"(?ms)^[ \t]*{name}[ \t]+\d+[ \t]*;(.*?)^[ \t]*END[ \t]+{name}\b", text)
    if m is None:
        return []
    out, cur = [], []
    for line in m.group(1).splitlines():
        for tok in line.split():
            if tok.startswith("#"):
                break
            end = tok.endswith(";")
            tok = tok[:-1] if end else tok
            if tok:
                cur.append(tok)
            if end:
                if cur:
                    out.append(cur)
                cur = []
    if cur:
        out.append(cur)
    return out


def _def_via_owners(text: str) -> tuple[int, dict[tuple[str, int, int], list[str]], list[str]]:
    """(DEF units per um, {(via, x, y in DEF units): [net, ...]}, nets of SPECIALNETS): the
    net of every via a NETS or SPECIALNETS routing statement places, in file order."""
    m = re.search(r"UNITS\s+DISTANCE\s+MICRONS\s+(\d+)", text)
    units = int(m.group(1)) if m else 1000
    owners: dict[tuple[str, int, int], list[str]] = {}
    special: list[str] = []
    for section in ("NETS", "SPECIALNETS"):
        for st in _def_section(text, section):
            if len(st) < 2 or st[0] != "-":
                continue
            net = st[1]
            if section == "SPECIALNETS":
                special.append(net)
            routing, layer_next, pt = False, False, None
            i = 2
            while i < len(st):
                tok = st[i]
                i += 1
                if tok == "+":
                    kw = st[i] if i < len(st) else ""
                    i += 1
                    if kw in _ROUTING:
                        routing, layer_next, pt = True, True, None
                    elif routing and kw in ("SHAPE", "STYLE", "MASK"):
                        i += 1
                    else:
                        routing = False
                    continue
                if not routing:
                    continue
                if tok == "NEW":
                    layer_next, pt = True, None
                elif layer_next:
                    layer_next = False
                elif tok == "(":
                    j = st.index(")", i) if ")" in st[i:] else len(st)
                    vals, i = st[i:j], j + 1
                    if len(vals) >= 2:
                        x = pt[0] if vals[0] == "*" and pt else _num(vals[0])
                        y = pt[1] if vals[1] == "*" and pt else _num(vals[1])
                        if x is not None and y is not None:
                            pt = (x, y)
                elif tok in ("MASK", "RECT"):
                    if tok == "MASK":
                        i += 1
                    elif i < len(st) and st[i] == "(":
                        i = (st.index(")", i) + 1) if ")" in st[i:] else len(st)
                elif tok in _ORIENTS or tok in ("DO", "BY", "STEP", "VIRTUAL", "TAPER", "TAPERRULE") \
                        or _num(tok) is not None:
                    if tok == "TAPERRULE":
                        i += 1
                elif pt is not None:
                    owners.setdefault((tok, pt[0], pt[1]), []).append(net)
    return units, owners, special


def _num(tok: str) -> int | None:
    try:
        return int(round(float(tok)))
    except ValueError:
        return None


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


def _width_fault(region: db.Region, d: int, near: db.Region | None = None) -> db.EdgePair | None:
    """The narrowest place where `region` is less than `d` wide (projection metrics: only
    facing edges count, not the chamfered corners of a 45-degree end), among those that
    touch `near` if given; None if there is none."""
    worst = None
    for ep in region.width_check(d, False, db.Metrics.Projection).each():
        if near is not None and not near.interacting(db.Region(ep.bbox())).count():
            continue
        if worst is None or ep.distance() < worst.distance():
            worst = ep
    return worst


class _Engine:
    """One layout's pieces, drawn flat with the design's pins into a layout of its own,
    through every rule."""

    def __init__(self, design: Design, rd: _Read) -> None:
        rd.settle_widths()
        self.design = design
        self.tech = rd.tech
        self.rd = rd
        # the engine works on a 10x finer grid where coordinates allow: the round ends of
        # paths and point pins are then drawn within 0.1 dbu of the true circles (KLayout's
        # own path polygons overshoot them by ~0.5 % of the radius)
        extent = max([abs(v) for v in design.die] + [abs(v) * rd.dbu for pcs in [*rd.metal, *rd.cuts.values()]
                                                      for pc in pcs for v in _box_coords(pc.poly.bbox())])
        self.scale = 10 if extent / (rd.dbu / 10) < 1e9 else 1
        self.dbu = rd.dbu / self.scale
        self.tol = max(1, int(round(TOL / self.dbu)))
        rd.metal = [[_scaled(pc, self.scale) for pc in pcs] for pcs in rd.metal]
        rd.cuts = {j: [_scaled(pc, self.scale) for pc in pcs] for j, pcs in rd.cuts.items()}
        self.report = rd.report
        self.def_names = rd.def_names
        self.layout = db.Layout()
        self.layout.dbu = self.dbu
        self.top = self.layout.create_cell("ERA_DRC")
        self.net_names = [n.name for n in design.nets]
        self.net_ix = {n: i for i, n in enumerate(self.net_names)}
        self.lookup = dict(self.net_ix)
        self.unknown_nets: set[str] = set()
        #: (kind, nets, layer) -> marker boxes (um) of every violating spot, not just the worst
        self.markers: dict[tuple, list[tuple[float, float, float, float]]] = {}
        self.report.markers = self.markers  # type: ignore[attr-defined]

    def d(self, um: float) -> int:
        return int(round(um / self.dbu))

    def um(self, v: float) -> float:
        return v * self.dbu

    def net_id(self, name: str) -> int:
        i = self.lookup.get(name)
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
        ly, tech = self.layout, self.tech
        n = len(tech.layers)
        self.M = [ly.layer() for _ in range(n)]  # routed copper of each design layer
        self.PN = [ly.layer() for _ in range(n)]  # the design's pins
        self.T = [ly.layer() for _ in range(n)]  # net labels
        self.C = {j: ly.layer() for j in self.rd.cuts}
        self.TC = {j: ly.layer() for j in self.rd.cuts}
        self.labels: list[tuple[str, int]] = []  # label text -> ("w", net) or ("p", pin)
        for li, pieces in enumerate(self.rd.metal):
            for pc in pieces:
                self.top.shapes(self.M[li]).insert(pc.poly)
                if pc.net is not None:
                    self._label(self.T[li], _inner(pc.poly), "w", self.net_id(pc.net))
        for j, pieces in self.rd.cuts.items():
            for pc in pieces:
                self.top.shapes(self.C[j]).insert(pc.poly)
                if pc.net is not None:
                    self._label(self.TC[j], _inner(pc.poly), "w", self.net_id(pc.net))
        self._draw_pins()
        self._extract()
        self._regions()
        self._shorts()
        self._stray_vias()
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
        self.report.stats.update(nets=len(self.design.nets), pieces=sum(len(p) for p in self.rd.metal),
                                 clusters=len(self.clusters))
        return self.report

    def _label(self, layer: int, where: db.Point, kind: str, ref: int) -> None:
        self.top.shapes(layer).insert(db.Text(f"{kind}{len(self.labels)}", db.Trans(where)))
        self.labels.append((kind, ref))

    def _draw_pins(self) -> None:
        self.pins: list[tuple[int, str, int]] = []  # (net, description, layer) per pin
        self.pin_layer_ok: list[bool] = []
        self.pin_polys: dict[int, list[tuple[int, db.Polygon]]] = {}  # pin -> its shapes (layer, polygon)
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
                    polys = [(li, _disc(db.DPoint(x, y) * (1 / self.dbu), r / self.dbu))]
                self.pin_polys[pid] = polys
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
            l2n.connect(pn[j], c[j])  # a via may land on a pin's own copper
            if j + 1 < n:
                l2n.connect(c[j], m[j + 1])
                l2n.connect(c[j], pn[j + 1])
        l2n.extract_netlist()
        self.l2n, self.lm, self.lc = l2n, m, c
        circuit = l2n.netlist().circuit_by_name(top.name)
        self.clusters = []  # (net object, names (net ids), pins)
        fresh = len(self.net_names) + 1
        self.cluster_id: list[int] = []
        self.cluster_of: dict[int, int] = {}  # LayoutToNetlist net's cluster_id -> cluster
        self.pin_cluster: dict[int, int] = {}
        self.multi: list[tuple[set[int], list[Short]]] = []  # clusters of several nets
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
            self.cluster_of[net.cluster_id] = k
            for p in pins:
                self.pin_cluster[p] = k
            if len(ids) == 1:
                cid = next(iter(ids))
            else:
                cid = fresh
                fresh += 1
                names = sorted(self.net_names[x] for x in ids)
                every = []  # each pair, where nothing touches (the cluster joins them all the same)
                for a in range(len(names)):
                    for b in range(a + 1, len(names)):
                        lname, pt = where[self.net_ix.get(names[b], self.lookup.get(names[b], -1))]
                        every.append(Short(names[a], names[b], lname, (self.um(pt.x), self.um(pt.y))))
                if ids:
                    self.multi.append((set(ids), every))
            if len(ids) > 1:
                self.shorted |= ids
            self.clusters.append((net, ids, pins))
            self.cluster_id.append(cid)
        self.n_ids = fresh

    def _regions(self) -> None:
        """Per layer: routed copper R and all copper A (with the pins), property 1 = net id."""
        n = len(self.M)
        self.R = [db.Region() for _ in range(n)]
        self.P = [db.Region() for _ in range(n)]
        self.CR = {j: db.Region() for j in self.C}
        own: dict[tuple[str, int, int], db.Region] = {}  # ("m" | "c", layer, net id) -> named pieces
        for key, groups in (("m", enumerate(self.rd.metal)), ("c", self.rd.cuts.items())):
            for i, pieces in groups:
                for pc in pieces:
                    own.setdefault((key, i, self.net_id(pc.net) if pc.net is not None else -1),
                                   db.Region()).insert(pc.poly)
        for k, (net, ids, _) in enumerate(self.clusters):
            cid = self.cluster_id[k]
            for key, layers, out, src in (("m", range(n), self.R, self.lm), ("c", sorted(self.C), self.CR, self.lc)):
                for i in layers:
                    mine = self.l2n.shapes_of_net(net, src[i], True)
                    if len(ids) < 2:
                        for poly in mine.each():
                            out[i].insert(db.PolygonWithProperties(poly, {1: cid}))
                        continue
                    # a short: each named piece keeps its own net (the other rules still apply
                    # to it), unnamed copper the cluster's (no net: skipped)
                    for nid in sorted(ids) + [-1]:
                        got = own.get((key, i, nid))
                        if got is not None:
                            for poly in got.interacting(mine).each():
                                out[i].insert(db.PolygonWithProperties(poly, {1: nid if nid >= 0 else cid}))
        # pins by design net (a pin belongs to its net whatever it touches)
        for ni, pl, poly in self._design_pin_polys():
            self.P[pl].insert(db.PolygonWithProperties(poly, {1: ni}))
        names = {ly.name: i for i, ly in enumerate(self.design.layers)}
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

    def _shorts(self) -> None:
        """In each connected cluster of several nets, the pairs of nets whose copper touches
        there: on a layer (not two design pins alone), or a cut of one net reaching into the
        other's metal. Copper without a name (a DEF via its text does not place) is the
        lowest-numbered net it touches, and shorts the others it touches."""
        found: dict[tuple[str, str], Short] = {}
        if not self.multi:
            return
        nets = set().union(*(ids for ids, _ in self.multi))
        t = self.tol
        wired: dict[tuple[int, int], db.Region] = {}
        pins: dict[tuple[int, int], db.Region] = {}
        cuts: dict[tuple[int, int], db.Region] = {}
        for li, pieces in enumerate(self.rd.metal):
            for pc in pieces:
                if pc.net is not None and self.net_id(pc.net) in nets:
                    wired.setdefault((li, self.net_id(pc.net)), db.Region()).insert(pc.poly)
        for j, pieces in self.rd.cuts.items():
            for pc in pieces:
                if pc.net is not None and self.net_id(pc.net) in nets:
                    cuts.setdefault((j, self.net_id(pc.net)), db.Region()).insert(pc.poly.sized(-t))
        names = {ly.name: i for i, ly in enumerate(self.design.layers)}
        for ni in sorted(x for x in nets if x < len(self.design.nets)):
            for pin in self.design.nets[ni].pins:
                if pin.layer in names:
                    for pl, poly in self._pin_polys(pin, names[pin.layer], names):
                        pins.setdefault((pl, ni), db.Region()).insert(poly)

        def copper(li: int, ni: int) -> db.Region:
            return wired.get((li, ni), db.Region()) + pins.get((li, ni), db.Region())

        def add(a: int, b: int, li: int, ra: db.Region, rb: db.Region) -> bool:
            meet = ra.sized(t) & rb.sized(t)
            if meet.is_empty():
                return False
            x, y = sorted((self.net_names[a], self.net_names[b]))
            c = meet.bbox().center()
            found.setdefault((x, y), Short(x, y, self.tech.layers[li].name, (self.um(c.x), self.um(c.y))))
            return True

        n = len(self.M)
        for ids, every in self.multi:
            s = sorted(ids)
            hit = False
            for li in range(n):
                for x, a in enumerate(s):
                    for b in s[x + 1:]:
                        wa, wb = wired.get((li, a)), wired.get((li, b))
                        if wa is not None and not wa.interacting(copper(li, b)).is_empty():
                            hit |= add(a, b, li, wa, copper(li, b))
                        elif wb is not None and not wb.interacting(copper(li, a)).is_empty():
                            hit |= add(a, b, li, copper(li, a), wb)
            for j in self.C:
                for a in s:
                    ca = cuts.get((j, a))
                    if ca is None:
                        continue
                    for b in s:
                        for li in (j, j + 1):
                            if b != a and li < n and not ca.interacting(copper(li, b)).is_empty():
                                hit |= add(a, b, li, ca, copper(li, b))
            hit |= self._unnamed_shorts(set(s), copper, add)
            if not hit:
                for sh in every:
                    found.setdefault((sh.net_a, sh.net_b), sh)
        self.report.shorts.extend(found[k] for k in sorted(found))

    def _unnamed_vias(self) -> dict[int, list[tuple[int, db.Polygon]]]:
        """{via: [(layer, metal polygon)]} of the DEF vias the text does not place (no net)."""
        per_via: dict[int, list[tuple[int, db.Polygon]]] = {}
        for li, pieces in enumerate(self.rd.metal):
            for pc in pieces:
                if pc.via >= 0 and pc.net is None:
                    per_via.setdefault(pc.via, []).append((li, pc.poly))
        return per_via

    def _unnamed_shorts(self, nets: set[int], copper, add) -> bool:
        """Unnamed vias (touching each other: one stack) among `nets`: the lowest net they
        touch against each other net they touch."""
        per_via = self._unnamed_vias()
        if not per_via:
            return False
        vids = sorted(per_via)
        touched: dict[int, dict[int, int]] = {}  # via -> {net: layer}
        for v in vids:
            for li, poly in per_via[v]:
                for ni in sorted(nets):
                    if ni not in touched.get(v, {}) and not copper(li, ni).interacting(db.Region(poly)).is_empty():
                        touched.setdefault(v, {})[ni] = li
        root = _stack_of(per_via)
        stacks: dict[int, dict[int, int]] = {}
        for v in vids:
            for ni, li in touched.get(v, {}).items():
                stacks.setdefault(root[v], {}).setdefault(ni, li)
        hit = False
        for got in stacks.values():
            if len(got) < 2:
                continue
            a = min(got)
            for b in sorted(got):
                if b != a:
                    li = got[b]
                    hit |= add(a, b, li, copper(li, a) if not copper(li, a).is_empty() else copper(li, b), copper(li, b))
        return hit

    def _stray_vias(self) -> None:
        """A DEF via the text does not place, in copper that touches no net: unnamed (unless
        it lies in the design's obstacles: a special net's via)."""
        per_via = self._unnamed_vias()
        unnamed = {self.cluster_id[k] for k, (_, ids, _) in enumerate(self.clusters) if not ids}
        if not per_via or not unnamed:
            return
        obst = [self._obstacle_region(i).sized(self.tol) for i in range(len(self.M))]
        for vid in sorted(per_via):
            parts = per_via[vid]
            li, poly = parts[0]
            if self._cluster_at(li, poly) not in unnamed:
                continue
            if all((db.Region(p) - obst[k]).is_empty() for k, p in parts):
                continue
            box = db.Box()
            for _, p in parts:
                box += p.bbox()
            self.report.unknown.append(Unknown(f"via {self.rd.via_names[vid]}", "via", self._bbox(box)))

    def _obstacle_region(self, i: int) -> db.Region:
        names = {ly.name: k for k, ly in enumerate(self.design.layers)}
        reg = db.Region()
        for ob in self.design.obstacles:
            if ob.layer is None or names.get(ob.layer) == i:
                for part in getattr(ob.polygon, "geoms", [ob.polygon]):
                    reg.insert(db.DPolygon([db.DPoint(x, y) for x, y in list(part.exterior.coords)[:-1]])
                               .to_itype(self.dbu))
        return reg

    def _design_pin_polys(self):
        """(net index, layer, polygon) of every shape of every pin of the design."""
        names = {ly.name: i for i, ly in enumerate(self.design.layers)}
        for ni, net in enumerate(self.design.nets):
            for pin in net.pins:
                li = names.get(pin.layer)
                if li is None:
                    continue
                for pl, poly in self._pin_polys(pin, li, names):
                    yield ni, pl, poly

    def _pin_polys(self, pin, li: int, names: dict[str, int]) -> list[tuple[int, db.Polygon]]:
        if pin.shapes:
            return [(names[sl], db.DPolygon(db.DBox(*sr)).to_itype(self.dbu)) for sl, sr in pin.shapes
                    if sl in names]
        if pin.rect is not None:
            return [(li, db.DPolygon(db.DBox(*pin.rect)).to_itype(self.dbu))]
        r = self.tech.layers[li].width / 2.0
        x, y = pin.at
        return [(li, _disc(db.DPoint(x, y) * (1 / self.dbu), r / self.dbu))]

    # ------------------------------------------------------------------ rules
    def _name(self, nid: int) -> str | None:
        """The net of a property; None for unnamed copper in a short."""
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

        def apart(x: db.Region, y: db.Region, d: int) -> list:
            f = x.separation_check(y, d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                   db.Region.NoRectFilter, False, _PC.DifferentPropertiesConstraint)
            b = y.separation_check(x, d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                   db.Region.NoRectFilter, False, _PC.DifferentPropertiesConstraint)
            return self._both(f, b)

        for wi, s in rows:
            d = self.d(s) - self.tol
            if wi > 0:
                # the copper at least wi wide, against other nets' copper: where it is routing's
                # (it reaches beyond the net's pins) against any, and any of it against their
                # routed copper; a wide part within the pins facing another net's pin is the
                # design's, as the native engine has it (`check._merged_wide`)
                h = self.d(wi / 2.0) - self.tol
                wide = _opening(A, h)
                pairs = apart(self._routed_wide(li, wide), A, d) + apart(wide, R, d)
            else:
                ep = A.space_check(d, False, _EUCLID, None, None, None, True, db.Region.NoOppositeFilter,
                                   db.Region.NoRectFilter, False, _PC.DifferentPropertiesConstraint)
                pairs = [(nets, ep) for nets, ep in self._both(ep, ep) if self._touches(routed, ep)]
            for (na, nb), ep in pairs:
                a, b = self._name(na), self._name(nb)
                if a is None or b is None or a == b:
                    continue
                note(a, b, self.um(ep.distance()), s, ep)
            # to obstacles: routed copper, the rule of the wider of the two
            if O.is_empty():
                continue
            if wi > 0:
                h = self.d(wi / 2.0) - self.tol
                wide_r, wide_o = self._routed_wide(li, _opening(A, h)), _opening(O, h)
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
                    if a is not None and 0 <= ok < len(self.obst_names):
                        note(a, self.obst_names[ok], self.um(ep.distance()), s, ep)
                if wi == 0:  # copper on an obstacle (`interacting` drops properties: test each)
                    for piece in x.and_(y, _PC.NoPropertyConstraint).each():
                        a = self._name(_prop(piece))
                        if a is None:
                            continue
                        pb = piece.bbox()
                        for ob in y.each():
                            if ob.bbox().overlaps(pb) and not db.Region(db.Polygon(ob)).interacting(
                                    db.Region(db.Polygon(piece))).is_empty():
                                # marked by the overlap's box (reported at its centre)
                                diag = db.Edge(pb.p1, pb.p2)
                                note(a, self.obst_names[_prop(ob)], 0.0, s, db.EdgePair(diag, diag))
        shorted = {(s.net_a, s.net_b) for s in self.report.shorts if s.layer == lt.name}
        for (a, b) in sorted(worst):
            if (a, b) in shorted:
                continue
            dist, req, loc = worst[(a, b)]
            self.report.spacing.append(Spacing(a, b, lt.name, round(dist, 6), req))
            self.report.spacing_locations.append(loc)

    def _routed_wide(self, li: int, wide: db.Region) -> db.Region:
        """The polygons of `wide` (each net's merged copper opened by a table row's width)
        that reach beyond the net's own pins: wide copper that routing made (a wire beside
        its own pin); a wide part within the pins is the design's, as the obstacles are."""
        beyond: dict[int, list[db.Polygon]] = {}
        for poly in wide.not_(self.P[li], _PC.SamePropertiesConstraint).each():
            if poly.area() > 0:
                beyond.setdefault(_prop(poly), []).append(db.Polygon(poly))
        out = db.Region()
        for poly in wide.each():
            mine = beyond.get(_prop(poly))
            if not mine:
                continue
            box, here = poly.bbox(), db.Region(db.Polygon(poly))
            if any(b.bbox().overlaps(box) and not here.interacting(db.Region(b)).is_empty() for b in mine):
                out.insert(poly)
        return out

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
        """Routed copper outside the die, one row per piece; a piece whose anchor (a wire's
        spine, a via's origin, else the piece itself) is, where off the die, inside its own
        net's pin that lies across the die edge is not off the die."""
        t = self.tol
        x0, y0, x1, y1 = (self.d(v) for v in self.design.die)
        rows = []
        for pc in self.rd.metal[li]:
            b = pc.poly.bbox()
            if b.left >= x0 - t and b.bottom >= y0 - t and b.right <= x1 + t and b.top <= y1 + t:
                continue
            name = self._piece_net(li, pc)
            if name is None or self._excused(name, pc, db.Box(x0 + t, y0 + t, x1 - t, y1 - t)):
                continue
            rows.append(OffDie(name, self.tech.layers[li].name, self._bbox(b)))
        self.report.off_die.extend(sorted(set(rows)))

    def _piece_net(self, li: int, pc: _Piece) -> str | None:
        if pc.net is not None:
            return self.net_names[self.net_id(pc.net)]
        cid = self._cluster_at(li, pc.poly)
        return None if cid is None else self._name(cid)

    def _cluster_at(self, li: int, poly: db.Polygon) -> int | None:
        """The cluster id of the copper a piece on layer `li` is part of."""
        net = self.l2n.probe_net(self.lm[li], _inner(poly))
        k = None if net is None else self.cluster_of.get(net.cluster_id)
        return None if k is None else self.cluster_id[k]

    def _excused(self, name: str, pc: _Piece, inner: db.Box) -> bool:
        if not hasattr(self, "edge_pins"):
            self.edge_pins: dict[int, db.Region] = {}
            t = self.tol
            x0, y0, x1, y1 = (self.d(v) for v in self.design.die)
            for ni, _, poly in self._design_pin_polys():
                b = poly.bbox()
                if b.left < x0 - t or b.bottom < y0 - t or b.right > x1 + t or b.top > y1 + t:
                    self.edge_pins.setdefault(ni, db.Region()).insert(poly)
            for ni in self.edge_pins:
                self.edge_pins[ni] = self.edge_pins[ni].sized(t)
        pins = self.edge_pins.get(self.net_ix.get(name, -1))
        if pins is None:
            return False
        a = pc.anchor
        if isinstance(a, db.Point):
            return not inner.contains(a) and any(p.inside(a) for p in pins.each())
        if isinstance(a, db.Edges):
            out = a.outside_part(db.Region(inner))
            return not out.is_empty() and out.outside_part(pins).is_empty()
        out = db.Region(pc.poly) - db.Region(inner)
        return not out.is_empty() and (out - pins).is_empty()

    def _cuts(self, j: int) -> None:
        v = self.tech.via(j)
        cuts = self.CR[j]
        shrunk = cuts.sized(-self.tol)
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
        d = self.d(v.cut_spacing) - self.tol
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
            if poly.area() >= need - AREA_TOL / (self.dbu * self.dbu):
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
        w, depth, within = self.d(rule.width), self.d(rule.spacing) - self.tol, self.d(rule.within)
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
        on = max(1, int(round(_EOL_ON_ROUTED / self.dbu)))
        beyond = None  # each net's routed copper outside its own pins
        for owner, wired, e, fp in fronts:
            fr = db.Region(fp)
            c = e.bbox().center()
            # the router's line end (its midpoint on routed copper), or a side of the design's pin
            mine = wired and not db.Region(db.Box(c.x - on, c.y - on, c.x + on, c.y + on)).interacting(routed).is_empty()
            hit_copper = self.A[li].and_(fr, _PC.NoPropertyConstraint)
            if not mine:  # only another net's routed copper beyond its own pins counts
                if beyond is None:
                    beyond = self.R[li].not_(self.P[li], _PC.SamePropertiesConstraint)
                allowed = {_prop(h) for h in beyond.and_(fr, _PC.NoPropertyConstraint).each() if h.area() > 0}
            cands = []
            for h in hit_copper.each():
                other = _prop(h)
                if other == owner or h.area() <= 0:
                    continue
                if not mine and other not in allowed:
                    continue
                cands.append((owner_name(other), h))
            if mine:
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
        shorted = {frozenset((s.net_a, s.net_b)) for s in self.report.shorts}  # the short says it
        self.report.end_of_line.extend(worst[k] for k in sorted(worst) if frozenset(k) not in shorted)

    def _opens(self, failed: set[str]) -> None:
        """A net whose pins are not all joined by its own copper. The clusters of the whole
        layout decide it for a net in no short; a net in a short (its cluster holds other nets'
        copper too) is judged on a connectivity pass of its own copper alone (`_own_groups`)."""
        own = self._own_groups(failed)
        for ni, net in enumerate(self.design.nets):
            if net.name in failed or len(net.pins) < 2:
                continue
            mine = [p for p, (n, _, _) in enumerate(self.pins) if n == ni]
            bad = [self.pins[p][1] for p in mine if self.pins[p][2] < 0]
            if bad:
                self.report.opens.append(Open(net.name, f"pin(s) on a layer not in the design: {bad}"))
                continue
            groups: dict[int, list[str]] = {}
            where = own.get(ni, self.pin_cluster)
            for p in mine:
                groups.setdefault(where.get(p, -1 - p), []).append(self.pins[p][1])
            if len(groups) > 1:
                parts = sorted(groups.values(), key=len, reverse=True)
                self.report.opens.append(Open(net.name, f"pins in {len(parts)} unconnected groups: " + "; ".join(
                    "[" + ", ".join(p) + "]" for p in parts)))

    def _bbox(self, b: db.Box) -> tuple[float, float, float, float]:
        return (self.um(b.left), self.um(b.bottom), self.um(b.right), self.um(b.top))

    def _own_groups(self, failed: set[str]) -> dict[int, dict[int, int]]:
        """{net: {pin: group}} for each design net in a short: its pins grouped by a
        `LayoutToNetlist` of its own copper alone (its named pieces and cuts, its pins, and
        the unnamed vias it owns), drawn into a layout of its own."""
        nets = [ni for ni in sorted(self.shorted) if ni < len(self.design.nets)
                and self.design.nets[ni].name not in failed and len(self.design.nets[ni].pins) > 1]
        if not nets:
            return {}
        unnamed = self._unnamed_owners(set(nets))
        n = len(self.M)
        out: dict[int, dict[int, int]] = {}
        for ni in nets:
            ly = db.Layout()
            ly.dbu = self.dbu
            top = ly.create_cell("ERA_DRC_NET")
            m = [ly.layer() for _ in range(n)]
            tx = [ly.layer() for _ in range(n)]
            c = {j: ly.layer() for j in self.C}

            def mine(pc: _Piece) -> bool:
                return (unnamed.get(pc.via) if pc.net is None else self.net_id(pc.net)) == ni

            for li, pieces in enumerate(self.rd.metal):
                for pc in pieces:
                    if mine(pc):
                        top.shapes(m[li]).insert(pc.poly)
            for j, pieces in self.rd.cuts.items():
                for pc in pieces:
                    if mine(pc):
                        top.shapes(c[j]).insert(pc.poly)
            pids = [p for p, (owner, _, li) in enumerate(self.pins) if owner == ni and li >= 0]
            for p in pids:
                for pl, poly in self.pin_polys.get(p, []):
                    top.shapes(m[pl]).insert(poly)
                    top.shapes(tx[pl]).insert(db.Text(f"p{p}", db.Trans(_inner(poly))))
            l2n = db.LayoutToNetlist(db.RecursiveShapeIterator(ly, top, []))
            lm = [l2n.make_layer(m[i], f"m{i}") for i in range(n)]
            lt = [l2n.make_text_layer(tx[i], f"t{i}") for i in range(n)]
            lc = {j: l2n.make_layer(c[j], f"c{j}") for j in self.C}
            for i in range(n):
                l2n.connect(lm[i])
                l2n.connect(lm[i], lt[i])
            for j in self.C:
                l2n.connect(lc[j])
                l2n.connect(lm[j], lc[j])
                if j + 1 < n:
                    l2n.connect(lc[j], lm[j + 1])
            l2n.extract_netlist()
            circuit = l2n.netlist().circuit_by_name(top.name)
            groups: dict[int, int] = {}
            for k, net in enumerate(circuit.each_net() if circuit is not None else []):
                for i in range(n):
                    for t in l2n.shapes_of_net(net, lt[i], True).each():
                        groups.setdefault(int(t.string[1:]), k)
            out[ni] = groups
        return out

    def _unnamed_owners(self, nets: set[int]) -> dict[int, int]:
        """{via: net} for the unnamed vias (DEF vias the text does not place) touching copper
        of `nets`: the lowest net whose wire or pin copper its metal touches, else the lowest
        touched by the unnamed vias stacked on it."""
        per_via = self._unnamed_vias()
        if not per_via:
            return {}
        copper: dict[int, db.Region] = {}
        for li, pieces in enumerate(self.rd.metal):
            for pc in pieces:
                if pc.net is not None:
                    copper.setdefault(li, db.Region()).insert(db.PolygonWithProperties(pc.poly, {1: self.net_id(pc.net)}))
        for ni, pl, poly in self._design_pin_polys():
            copper.setdefault(pl, db.Region()).insert(db.PolygonWithProperties(poly, {1: ni}))
        direct: dict[int, set[int]] = {}
        for v, parts in per_via.items():
            got: set[int] = set()
            for li, poly in parts:
                if li in copper:
                    got |= {_prop(h) for h in copper[li].interacting(db.Region(poly)).each()}
            direct[v] = got
        vids = sorted(per_via)
        root = _stack_of(per_via)
        stack: dict[int, set[int]] = {}
        for v in vids:
            stack.setdefault(root[v], set()).update(direct[v])
        out = {}
        for v in vids:
            got = direct[v] or stack[root[v]]
            if got and min(got) in nets:
                out[v] = min(got)
        return out


def _stack_of(per_via: dict[int, list[tuple[int, db.Polygon]]]) -> dict[int, int]:
    """{via: its stack}: vias whose metal touches on a layer are one stack (union-find),
    named by one of its vias."""
    vids = sorted(per_via)
    group = {v: v for v in vids}

    def find(v: int) -> int:
        while group[v] != v:
            group[v] = group[group[v]]
            v = group[v]
        return v

    for x, v in enumerate(vids):
        for w in vids[x + 1:]:
            if any(la == lb and not db.Region(pa).interacting(db.Region(pb)).is_empty()
                   for la, pa in per_via[v] for lb, pb in per_via[w]):
                group[find(w)] = find(v)
    return {v: find(v) for v in vids}


def _opening(region: db.Region, h: int) -> db.Region:
    """The part of each net's (each property's) merged shapes at least ``2 h`` wide: shrunk
    by `h`, grown back, clipped to the shapes, keeping the property (``&`` would drop it).
    Both sizings keep whole mitres (mode 4, `_WIDE_MODE`), as `tech.wide_part` does with
    Shapely: with KLayout's default (mode 2), which cuts a corner sharper than 90 degrees
    off at its own depth, an acute notch's corner left a sliver that grew back "wide"
    (ispd18_test1's net154 by inst4189/A0, `test_drc.py test_acute_notch_is_not_wide_klayout`).
    The shrunk shapes are clipped to the shapes too: KLayout's negative sizing of a polygon
    with many short edges (a round path end's disc) can leave a sliver outside it, which
    grown back would make a narrow wire "wide" (drc_agree --table, seed 337)."""
    return region.sized(-h, _WIDE_MODE).and_(region, _PC.SamePropertiesConstraint).sized(h, _WIDE_MODE).and_(
        region, _PC.SamePropertiesConstraint)


_WIDE_MODE = 4  # Region.sized without a corner limit (KLayout caps a mitre at about 10 times the size)


def _box_coords(b: db.Box) -> tuple[int, int, int, int]:
    return (b.left, b.bottom, b.right, b.top)


def _disc(c: db.DPoint, r: float, n: int = 256) -> db.Polygon:
    """A disc of radius `r` (dbu) about `c`: `n` vertices on the circle, rounded to the grid."""
    return db.Polygon([db.Point(round(c.x + r * math.cos(2 * math.pi * k / n)),
                                round(c.y + r * math.sin(2 * math.pi * k / n))) for k in range(n)])


def _scaled(pc: _Piece, f: int) -> _Piece:
    """A piece on a grid `f` times finer; a round-ended path as its flat-ended polygon (KLayout's
    joins) and a disc at each end."""
    if f == 1 and pc.round_path is None:
        return pc
    t = db.ICplxTrans(float(f))
    poly = pc.poly.transformed(t)
    if pc.round_path is not None:
        pts = [db.DPoint(p.x * f, p.y * f) for p in pc.round_path.each_point()]
        r = pc.round_path.width * f / 2.0
        parts = [_disc(pts[0], r), _disc(pts[-1], r)]
        if len({(p.x, p.y) for p in pts}) > 1:
            parts.append(db.DPath(pts, 2 * r, 0, 0, False).polygon().to_itype(1.0))
        merged = list(db.Region(parts).merged().each())
        if len(merged) == 1:
            poly = merged[0]
    a = pc.anchor
    if isinstance(a, db.Edges):
        a = a.transformed(t)
    elif isinstance(a, db.Point):
        a = db.Point(a.x * f, a.y * f)
    return pc._replace(poly=poly, anchor=a, round_path=None)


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
