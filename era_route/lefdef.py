"""Import a placed LEF/DEF design as a routing problem (`load_def`).

Geometry (cell pin shapes, cell OBS, IO pin shapes, special-net wiring and vias, routing
blockages) comes from KLayout's LEF/DEF reader; connectivity (COMPONENTS, PINS, NETS,
SPECIALNETS), the DEF units, the die and the TRACKS come from a small tokenizer over the
DEF text; the routing layers (per layer: width, minimum spacing, SPACINGTABLE, pitch,
direction), the cut layers' spacing, the fixed VIA definitions and the VIARULE GENERATE
rules from a small tokenizer over the LEF technology. See docs/lefdef.md for the decisions
(every LEF routing layer with its own rules, one via per layer pair with its real
rectangles, one node grid for all layers, the wiring modes, the spelling of net names).

The result is an `ImportedDesign`: a `model.Design` (so `route`, `check_gds` and every
writer take it as is) that also carries the input DEF text and what the routed-DEF writer
(`outputs.def_routed`) needs to add `+ ROUTED` wiring to it, plus `warnings`: one line per
construct that was not imported as such (never silently dropped).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

from shapely.geometry import box

from .errors import DesignError
from .model import Design, EndOfLine, GridSpec, Layer, Net, Obstacle, Pin, Rules, SpacingTable, ViaDef, ViaShape

__all__ = ["ImportedDesign", "DefSource", "LefLayer", "LefVia", "LefViaRule", "load_def", "parse_lef_tech",
           "parse_def", "unescape", "DEFAULT_MAX_NODES", "WIRING_MODES", "DEFAULT_WIRING"]

DEFAULT_MAX_NODES = 40_000_000  # the grid coarsens (pitch doubles) until it fits
DEFAULT_VIA_COST = 3.0
MAX_ALTERNATE_VIAS = 4  # per pair: other fixed LEF vias kept for pin access
#: `load_def(wiring=...)`: "octilinear" (all eight moves on every layer) or "manhattan" (each
#: layer its LEF preferred direction only; a layer without DIRECTION horizontal and vertical).
WIRING_MODES = ("octilinear", "manhattan")
DEFAULT_WIRING = "octilinear"

_TOKEN = re.compile(r'"[^"]*"|;|[^\s;]+')


# --------------------------------------------------------------------------- tokenizer


def _tokens(text: str) -> Iterator[tuple[str, int]]:
    """(token, offset) over LEF/DEF text: '#' comments dropped, quoted strings kept whole."""
    for line_start, line in _lines(text):
        for m in _TOKEN.finditer(line):
            tok = m.group()
            if tok.startswith("#"):
                break
            yield tok, line_start + m.start()


def _lines(text: str) -> Iterator[tuple[int, str]]:
    pos = 0
    for line in text.splitlines(keepends=True):
        yield pos, line
        pos += len(line)


def _num(tok: str, where: str) -> float:
    try:
        return float(tok)
    except ValueError:
        raise DesignError(where, f"expected a number, got {tok!r}") from None


# --------------------------------------------------------------------------- LEF technology


@dataclass(frozen=True)
class LefLayer:
    name: str
    type: str  # ROUTING, CUT, MASTERSLICE, OVERLAP, ...
    direction: str = ""  # HORIZONTAL / VERTICAL ("" if not given)
    pitch: float = 0.0
    width: float = 0.0
    spacing: float = 0.0  # minimum spacing: plain SPACING or the first SPACINGTABLE entry
    # SPACINGTABLE PARALLELRUNLENGTH: (run lengths, widths, rows of spacings per width)
    spacing_table: tuple[tuple[float, ...], tuple[float, ...], tuple[tuple[float, ...], ...]] | None = None
    min_area: float = 0.0  # AREA (um^2), 0 if not given
    # SPACING s ENDOFLINE w WITHIN d (the first such rule without PARALLELEDGE etc.): (s, w, d)
    end_of_line: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class LefVia:
    name: str
    default: bool
    rects: tuple[tuple[str, tuple[float, float, float, float]], ...]  # (layer, x0 y0 x1 y1)
    generated: bool = False  # a VIARULE-form via (not a fixed one)


@dataclass(frozen=True)
class LefViaRule:
    """A ``VIARULE ... GENERATE``: per metal layer its enclosure of the cut (``ENCLOSURE a b``,
    or the LEF 5.5 ``DIRECTION`` / ``OVERHANG`` / ``METALOVERHANG`` form as (along, across,
    direction)), and the cut layer's rectangle and array spacing."""

    name: str
    default: bool
    metals: tuple[tuple[str, tuple[float, float], str], ...]  # (layer, (a, b), direction or "")
    cut_layer: str
    cut: tuple[float, float, float, float]
    cut_pitch: tuple[float, float] = (0.0, 0.0)


@dataclass
class LefTech:
    layers: list[LefLayer] = field(default_factory=list)  # file order (bottom to top)
    vias: list[LefVia] = field(default_factory=list)
    rules: list[LefViaRule] = field(default_factory=list)  # VIARULE GENERATE
    warnings: list[str] = field(default_factory=list)


_LEF_BLOCKS = {"MACRO", "SITE", "VIARULE", "NONDEFAULTRULE", "PROPERTYDEFINITIONS", "UNITS",
               "ARRAY", "SPACING", "IRDROP", "NOISETABLE", "CORRECTIONTABLE", "MAXVIASTACK_"}


def parse_lef_tech(texts: Sequence[tuple[str, str]]) -> LefTech:
    """Layers and fixed vias of LEF files given as (name, text); macros are skipped (KLayout
    reads their geometry). Later files add to earlier ones (a layer defined twice keeps the
    first definition, as LEF readers do)."""
    tech = LefTech()
    seen_layers: set[str] = set()
    seen_vias: set[str] = set()
    for fname, text in texts:
        toks = [t for t, _ in _tokens(text)]
        i, n = 0, len(toks)
        while i < n:
            t = toks[i].upper()
            if t == "LAYER" and i + 1 < n:
                name = toks[i + 1]
                j, layer = _lef_layer(toks, i + 2, name, fname)
                if name not in seen_layers:
                    seen_layers.add(name)
                    tech.layers.append(layer)
                i = j
            elif t == "VIA" and i + 1 < n:
                name = toks[i + 1]
                j, via = _lef_via(toks, i + 2, name)
                if name not in seen_vias:
                    seen_vias.add(name)
                    tech.vias.append(via)
                i = j
            elif t == "VIARULE" and i + 2 < n and toks[i + 2].upper() == "GENERATE":
                name = toks[i + 1]
                j, rule = _lef_viarule(toks, i + 2, name, fname)
                if rule is not None and all(r.name != name for r in tech.rules):
                    tech.rules.append(rule)
                i = j
            elif t == "BEGINEXT":
                while i < n and toks[i].upper() != "ENDEXT":
                    i += 1
                i += 1
            elif t in _LEF_BLOCKS and i + 1 < n:
                end = toks[i + 1] if t not in ("PROPERTYDEFINITIONS", "UNITS", "SPACING") else t
                i = _skip_to_end(toks, i + 1, end)
            elif t == "END":
                i += 2  # END LIBRARY
            else:
                while i < n and toks[i] != ";":
                    i += 1
                i += 1
    return tech


def _skip_to_end(toks: list[str], i: int, name: str) -> int:
    n = len(toks)
    while i < n - 1:
        if toks[i].upper() == "END" and toks[i + 1] == name:
            return i + 2
        i += 1
    return n


def _statements(toks: list[str], i: int, name: str) -> tuple[int, list[list[str]]]:
    """Statements (token lists without the ';') of a block up to `END name`."""
    out: list[list[str]] = []
    cur: list[str] = []
    n = len(toks)
    while i < n:
        t = toks[i]
        if t.upper() == "END" and i + 1 < n and toks[i + 1] == name and not cur:
            return i + 2, out
        if t == ";":
            out.append(cur)
            cur = []
        else:
            cur.append(t)
        i += 1
    return n, out


def _lef_layer(toks: list[str], i: int, name: str, fname: str) -> tuple[int, LefLayer]:
    j, stmts = _statements(toks, i, name)
    kind, direction, pitch, width, spacing = "", "", 0.0, 0.0, None
    table = None
    min_area, eol = 0.0, None
    for st in stmts:
        if not st:
            continue
        key = st[0].upper()
        where = f"{fname}: LAYER {name} {key}"
        if key == "TYPE" and len(st) > 1:
            kind = st[1].upper()
        elif key == "DIRECTION" and len(st) > 1:
            direction = st[1].upper()
        elif key == "PITCH" and len(st) > 1:
            pitch = min(_num(v, where) for v in st[1:3])
        elif key == "WIDTH" and len(st) > 1:
            width = _num(st[1], where)
        elif key == "SPACING" and len(st) == 2:  # plain minimum spacing (no EOL/RANGE rule)
            v = _num(st[1], where)
            spacing = v if spacing is None else min(spacing, v)
        elif (key == "SPACING" and len(st) == 6 and st[2].upper() == "ENDOFLINE"
              and st[4].upper() == "WITHIN" and eol is None):
            eol = (_num(st[1], where), _num(st[3], where), _num(st[5], where))
        elif key == "AREA" and len(st) == 2 and kind in ("ROUTING", ""):
            min_area = _num(st[1], where)
        elif key == "SPACINGTABLE":
            up = [t.upper() for t in st]
            if len(up) > 1 and up[1] == "PARALLELRUNLENGTH" and "WIDTH" in up:
                k = up.index("WIDTH")
                lengths = tuple(_num(v, where) for v in st[2:k])
                widths: list[float] = []
                rows: list[tuple[float, ...]] = []
                while k < len(st) and up[k] == "WIDTH":
                    vals = []
                    m = k + 1
                    while m < len(st) and up[m] != "WIDTH":
                        vals.append(_num(st[m], where))
                        m += 1
                    if len(vals) != len(lengths) + 1:  # not a table this reader understands
                        widths, rows = [], []
                        break
                    widths.append(vals[0])
                    rows.append(tuple(vals[1:]))
                    k = m
                if lengths and rows:
                    if table is None:  # the first PARALLELRUNLENGTH table of the layer
                        table = (lengths, tuple(widths), tuple(rows))
                    v = rows[0][0]  # the first row: width 0, shortest run length
                    spacing = v if spacing is None else min(spacing, v)
    return j, LefLayer(name, kind, direction, pitch, width, spacing or 0.0, table, min_area, eol)


def _lef_viarule(toks: list[str], i: int, name: str, fname: str) -> tuple[int, LefViaRule | None]:
    """A VIARULE GENERATE block (i at GENERATE); None for a rule this importer cannot use."""
    j, stmts = _statements(toks, i, name)
    default = False
    layers: list[dict] = []
    for st in stmts:
        while st and st[0].upper() in ("GENERATE", "DEFAULT"):
            default = default or st[0].upper() == "DEFAULT"
            st = st[1:]
        if not st:
            continue
        key = st[0].upper()
        where = f"{fname}: VIARULE {name} {key}"
        if key == "LAYER" and len(st) > 1:
            layers.append({"name": st[1]})
        elif not layers:
            continue
        elif key == "ENCLOSURE" and len(st) > 2:
            layers[-1]["enc"] = (_num(st[1], where), _num(st[2], where))
        elif key == "DIRECTION" and len(st) > 1:
            layers[-1]["dir"] = st[1].upper()
        elif key == "OVERHANG" and len(st) > 1:
            layers[-1]["over"] = _num(st[1], where)
        elif key == "METALOVERHANG" and len(st) > 1:
            layers[-1]["mover"] = _num(st[1], where)
        elif key == "RECT" and len(st) > 4:
            x0, y0, x1, y1 = (_num(v, where) for v in st[-4:])
            layers[-1]["rect"] = (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
        elif key == "SPACING" and len(st) > 3:
            layers[-1]["pitch"] = (_num(st[1], where), _num(st[3], where))
    cuts = [d for d in layers if "rect" in d]
    metals = [d for d in layers if "rect" not in d]
    if len(cuts) != 1 or len(metals) != 2:
        return j, None
    out = []
    for d in metals:
        if "enc" in d:
            out.append((d["name"], d["enc"], ""))
        else:  # LEF 5.5: OVERHANG along the layer's DIRECTION, METALOVERHANG across it
            out.append((d["name"], (d.get("over", 0.0), d.get("mover", 0.0)), d.get("dir", "")))
    c = cuts[0]
    return j, LefViaRule(name, default, tuple(out), c["name"], c["rect"], c.get("pitch", (0.0, 0.0)))


def _lef_via(toks: list[str], i: int, name: str) -> tuple[int, LefVia]:
    default = i < len(toks) and toks[i].upper() == "DEFAULT"
    if default:
        i += 1
    j, stmts = _statements(toks, i, name)
    rects: list[tuple[str, tuple[float, float, float, float]]] = []
    layer = None
    generated = False
    for st in stmts:
        if not st:
            continue
        key = st[0].upper()
        if key == "LAYER" and len(st) > 1:
            layer = st[1]
        elif key == "RECT" and layer is not None:
            vals = [t for t in st[1:] if t.upper() != "MASK"]
            if vals and vals[0].isdigit() and len(vals) == 5:  # MASK n form
                vals = vals[1:]
            if len(vals) >= 4:
                x0, y0, x1, y1 = (float(v) for v in vals[-4:])
                rects.append((layer, (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))))
        elif key == "POLYGON" and layer is not None:
            vals = [float(v) for v in st[1:] if _is_float(v)]
            xs, ys = vals[0::2], vals[1::2]
            if xs and ys:
                rects.append((layer, (min(xs), min(ys), max(xs), max(ys))))
        elif key in ("VIARULE", "CUTSIZE"):
            generated = True
    return j, LefVia(name, default, tuple(rects), generated)


def _is_float(v: str) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------- DEF text


@dataclass
class DefNet:
    name: str
    terms: list[tuple[str, str]]  # (component or "PIN", pin name)
    use: str = "SIGNAL"
    routed: bool = False  # already has wiring
    unsupported: list[str] = field(default_factory=list)  # '+ KEYWORD's not imported


@dataclass
class DefInfo:
    design: str = ""
    units: int = 0  # DEF database units per um
    die: tuple[float, float, float, float] | None = None  # um
    die_polygon: bool = False
    tracks: list[tuple[str, float, int, float, list[str]]] = field(default_factory=list)  # axis start n step layers
    components: set[str] = field(default_factory=set)
    io_pins: dict[str, tuple[str, str]] = field(default_factory=dict)  # pin -> (net, use)
    nets: list[DefNet] = field(default_factory=list)
    special: list[str] = field(default_factory=list)
    via_names: set[str] = field(default_factory=set)  # the DEF's own VIAS
    sections: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


_KNOWN_SECTIONS = {"VERSION", "NAMESCASESENSITIVE", "DIVIDERCHAR", "BUSBITCHARS", "DESIGN", "UNITS",
                   "DIEAREA", "TRACKS", "GCELLGRID", "ROW", "VIAS", "COMPONENTS", "PINS", "NETS",
                   "SPECIALNETS", "BLOCKAGES", "HISTORY", "PROPERTYDEFINITIONS", "TECHNOLOGY",
                   "END", "FILLS", "NONDEFAULTRULES", "REGIONS", "GROUPS", "PINPROPERTIES",
                   "COMPONENTMASKSHIFT", "SCANCHAINS", "STYLES", "SLOTS", "BEGINEXT"}
# sections whose content the router does not use; KLayout reads the geometry of some of them
_IGNORED_SECTIONS = {
    "GCELLGRID": None, "ROW": None, "HISTORY": None, "PROPERTYDEFINITIONS": None, "VIAS": None,
    "TECHNOLOGY": None, "SCANCHAINS": None, "PINPROPERTIES": None, "COMPONENTMASKSHIFT": None,
    "REGIONS": "REGIONS (placement regions) ignored: they do not constrain routing",
    "GROUPS": "GROUPS ignored: they do not constrain routing",
    "FILLS": "FILLS: metal fill read as obstacles",
    "BLOCKAGES": "BLOCKAGES: routing blockages read as obstacles on their layer (placement blockages ignored)",
    "NONDEFAULTRULES": "NONDEFAULTRULES ignored: every net is routed with the default width and spacing",
    "STYLES": "STYLES ignored", "SLOTS": "SLOTS ignored",
}


def parse_def(text: str, where: str = "DEF") -> DefInfo:
    """What the importer needs from DEF text; geometry is left to KLayout."""
    info = DefInfo()
    toks = list(_tokens(text))
    n = len(toks)
    i = 0

    def stmt(i: int) -> tuple[int, list[str]]:
        out = []
        while i < n and toks[i][0] != ";":
            out.append(toks[i][0])
            i += 1
        return i + 1, out

    while i < n:
        t = toks[i][0]
        T = t.upper()
        if T not in _KNOWN_SECTIONS:
            info.warnings.append(f"DEF: unknown statement {t!r} skipped")
            i, _ = stmt(i)
            continue
        info.sections.append(T)
        if T == "END":
            if i + 1 < n and toks[i + 1][0].upper() == "DESIGN":
                break
            i += 2
            continue
        if T == "BEGINEXT":
            while i < n and toks[i][0].upper() != "ENDEXT":
                i += 1
            i += 1
            continue
        if T == "DESIGN":
            i, st = stmt(i)
            info.design = st[1] if len(st) > 1 else ""
        elif T == "UNITS":
            i, st = stmt(i)
            try:
                info.units = int(float(st[3]))
            except (IndexError, ValueError):
                raise DesignError(f"{where}: UNITS", "expected UNITS DISTANCE MICRONS <n> ;") from None
        elif T == "DIEAREA":
            i, st = stmt(i)
            nums = [float(v) for v in st if _is_float(v)]
            xs, ys = nums[0::2], nums[1::2]
            if len(xs) < 2 or not info.units:
                raise DesignError(f"{where}: DIEAREA", "expected DIEAREA ( x0 y0 ) ( x1 y1 ) ; after UNITS")
            u = info.units
            info.die = (min(xs) / u, min(ys) / u, max(xs) / u, max(ys) / u)
            if len(xs) > 2:
                info.die_polygon = True
                info.warnings.append("DEF: DIEAREA is a polygon: its bounding box is the routing area")
        elif T == "TRACKS":
            i, st = stmt(i)
            try:
                axis, start, count, step = st[1].upper(), float(st[2]), int(st[4]), float(st[6])
            except (IndexError, ValueError):
                info.warnings.append(f"DEF: TRACKS statement {' '.join(st)!r} not understood, ignored")
                continue
            up = [s.upper() for s in st]
            lays = st[up.index("LAYER") + 1:] if "LAYER" in up else []
            info.tracks.append((axis, start, count, step, lays))
        elif T in ("COMPONENTS", "PINS", "NETS", "SPECIALNETS", "BLOCKAGES", "FILLS", "VIAS",
                   "NONDEFAULTRULES", "REGIONS", "GROUPS", "SCANCHAINS", "PINPROPERTIES", "STYLES",
                   "SLOTS", "PROPERTYDEFINITIONS", "COMPONENTMASKSHIFT"):
            if T == "PROPERTYDEFINITIONS":
                while i < n - 1 and not (toks[i][0].upper() == "END" and toks[i + 1][0].upper() == T):
                    i += 1
                i += 2
                continue
            i, _ = stmt(i)
            items: list[list[str]] = []
            while i < n and not (toks[i][0].upper() == "END" and i + 1 < n and toks[i + 1][0].upper() == T):
                i, st = stmt(i)
                if st:
                    items.append(st)
            i += 2
            if T == "COMPONENTS":
                info.components = {st[1] for st in items if len(st) > 1}
            elif T == "PINS":
                for st in items:
                    _def_pin(st, info)
            elif T == "NETS":
                for st in items:
                    info.nets.append(_def_net(st))
            elif T == "SPECIALNETS":
                info.special = [st[1] for st in items if len(st) > 1]
            elif T == "VIAS":
                info.via_names = {st[1] for st in items if len(st) > 1 and st[0] == "-"}
            note = _IGNORED_SECTIONS.get(T)
            if note and items:
                info.warnings.append(f"DEF: {note} ({len(items)} item(s))")
        else:
            i, st = stmt(i)
            note = _IGNORED_SECTIONS.get(T)
            if note:
                info.warnings.append(f"DEF: {note}")
    if not info.units:
        raise DesignError(f"{where}: UNITS", "no UNITS DISTANCE MICRONS statement")
    if info.die is None:
        raise DesignError(f"{where}: DIEAREA", "no DIEAREA statement")
    return info


def _def_pin(st: list[str], info: DefInfo) -> None:
    name = st[1] if len(st) > 1 else ""
    up = [s.upper() for s in st]
    net = name
    use = "SIGNAL"
    for k, s in enumerate(up):
        if s == "NET" and k + 1 < len(st) and up[k - 1] == "+":
            net = st[k + 1]
        if s == "USE" and k + 1 < len(st):
            use = up[k + 1]
        if s == "SPECIAL" and up[k - 1] == "+":
            use = use if use != "SIGNAL" else "SPECIAL"
    info.io_pins[name] = (net, use)


def _def_net(st: list[str]) -> DefNet:
    net = DefNet(name=st[1] if len(st) > 1 else "", terms=[])
    k, m = 2, len(st)
    while k < m:
        t = st[k]
        if t == "(" and k + 3 < m and st[k + 3] == ")":
            net.terms.append((st[k + 1], st[k + 2]))
            k += 4
            continue
        if t == "(" and k + 4 < m and st[k + 4] == ")" and st[k + 3].upper() == "+":  # ( c p + SYNTHESIZED )
            net.terms.append((st[k + 1], st[k + 2]))
            k += 5
            continue
        if t == "+" and k + 1 < m:
            key = st[k + 1].upper()
            if key == "USE" and k + 2 < m:
                net.use = st[k + 2].upper()
            elif key in ("ROUTED", "FIXED", "COVER", "NOSHIELD"):
                net.routed = True
            elif key not in ("SOURCE", "WEIGHT", "ORIGINAL", "PATTERN", "PROPERTY"):
                net.unsupported.append(key)
            k += 2
            continue
        k += 1
    return net


# --------------------------------------------------------------------------- the design


@dataclass(frozen=True)
class DefSource:
    """What the routed-DEF writer needs: the input text and how model names map back."""

    def_path: str
    lef_paths: tuple[str, ...]
    text: str
    units: int  # DEF database units per um
    via_names: tuple[str, ...]  # LEF via (or generated via) used for design.vias[i]
    skipped_nets: tuple[str, ...]  # NETS entries not routed (power, single pin, pre-routed)
    warnings: tuple[str, ...]
    # vias made from a VIARULE GENERATE (no fixed LEF via for the pair): (name, ((layer,
    # rect um), ...) bottom, cut, top); the routed DEF defines the ones it uses in VIAS
    generated_vias: tuple[tuple[str, tuple[tuple[str, tuple[float, float, float, float]], ...]], ...] = ()
    # the metal of a LEF via narrower than its layer's wire, which the model widens (pair,
    # shape as `Via.alt`, layer name, widened rect um about the via's centre): the routed DEF
    # covers it with a wire of the layer's width over that rect, so it draws what the model is
    via_patches: tuple[tuple[int, int, str, tuple[float, float, float, float]], ...] = ()
    wiring: str = DEFAULT_WIRING
    fine: bool = False  # some layer's width + spacing is more than the pitch


@dataclass(frozen=True)
class ImportedDesign(Design):
    """A `Design` imported from LEF/DEF; `imported` keeps the input for the routed DEF."""

    imported: DefSource | None = field(default=None, compare=False)

    @property
    def warnings(self) -> tuple[str, ...]:
        return self.imported.warnings if self.imported is not None else ()


def _read(path: str, what: str) -> str:
    try:
        with open(path, encoding="utf-8", errors="surrogateescape", newline="") as fh:
            return fh.read()
    except FileNotFoundError:
        raise DesignError("", f"{what} file not found: {path!r}") from None
    except IsADirectoryError:
        raise DesignError("", f"{what} {path!r} is a directory") from None
    except OSError as exc:
        raise DesignError("", f"cannot read {what} file {path!r}: {exc.strerror or exc}") from None


def unescape(name: str) -> str:
    """A DEF/LEF name without its escape backslashes, as KLayout's reader reports it
    (``a\\[1\\]`` -> ``a[1]``). The imported design keeps the DEF spelling; this is how a
    reader of the routed DEF spells it back."""
    return name.replace("\\", "")


_key = unescape


def load_def(def_path: str | os.PathLike, lef_paths: Sequence[str | os.PathLike], *,
             layers: int | Sequence[str] | None = None, pitch: float | None = None,
             via_cost: float = DEFAULT_VIA_COST, max_nodes: int = DEFAULT_MAX_NODES,
             wiring: str = DEFAULT_WIRING, wrong_way_cost: int | None = None) -> ImportedDesign:
    """Import a placed DEF with its LEF files (technology first, then cells).

    Every routing layer gets its own LEF WIDTH, minimum SPACING, SPACINGTABLE and DIRECTION;
    every adjacent pair its via (a fixed LEF VIA with its real rectangles, else one made from
    a VIARULE GENERATE). See docs/lefdef.md.
    layers: the routing layers to use: None = every routing layer of the LEF stack; an int =
    that many from the lowest pin layer; or a list of adjacent LEF layer names. A terminal
    whose pin shapes are all on layers not routed is mapped onto the nearest routed layer
    (with a warning).
    pitch: node pitch in um (default: the gcd of the TRACKS steps if >= (w + s) / 4 of the
    lowest routed layer, else the divisor of that layer's TRACKS step nearest above its
    (w + s) / 2; doubled until the grid has at most `max_nodes` nodes).
    wiring: "octilinear" (default: all eight moves on every layer) or "manhattan" (each
    layer its LEF preferred direction only, wrong-way banned).
    wrong_way_cost: a move across a layer's LEF DIRECTION costs this many times its length
    (`Layer.wrong_way_cost`; with "manhattan", such moves are then allowed, costed, not banned).
    Net names are kept as the DEF spells them (escapes included; `unescape` gives KLayout's
    reading). Raises `DesignError` for input that cannot be imported; everything imported only
    approximately is listed in `design.warnings`.
    """
    import klayout.db as db

    dpath = os.path.abspath(os.fspath(def_path))
    lpaths = [os.path.abspath(os.fspath(p)) for p in lef_paths]
    if not lpaths:
        raise DesignError("--lef", "a DEF design needs at least one LEF file (technology and cells)")
    text = _read(dpath, "DEF")
    lef_texts = [(os.path.basename(p), _read(p, "LEF")) for p in lpaths]
    info = parse_def(text, os.path.basename(dpath))
    tech = parse_lef_tech(lef_texts)
    warnings: list[str] = list(tech.warnings) + list(info.warnings)
    units = info.units

    routing = [ly for ly in tech.layers if ly.type == "ROUTING"]
    if not routing:
        raise DesignError("--lef", "the LEF files define no TYPE ROUTING layer (give the technology LEF)")

    # geometry through KLayout -------------------------------------------------------
    opt = db.LoadLayoutOptions()
    cfg = opt.lefdef_config
    cfg.read_lef_with_def = False
    cfg.paths_relative_to_cwd = True
    cfg.lef_files = lpaths
    cfg.macro_resolution_mode = 1  # FOREIGN macros: use the LEF geometry, not ghost cells
    cfg.dbu = 1.0 / units
    cfg.net_property_name = 1
    cfg.instance_property_name = 1
    cfg.pin_property_name = 1
    cfg.produce_blockages = True
    cfg.produce_fills = True
    cfg.produce_labels = True  # (read and ignored: without them KLayout warns per label)
    cfg.produce_lef_labels = True
    opt.lefdef_config = cfg
    layout = db.Layout()
    try:
        layout.read(dpath, opt)
    except RuntimeError as exc:
        raise DesignError("", f"KLayout cannot read {dpath!r}: {str(exc).splitlines()[0]}") from None
    top = layout.top_cell()
    if top is None:
        raise DesignError("", f"KLayout read no design from {dpath!r}")
    inst_cells = {c.name for c in (layout.cell(i) for i in top.each_child_cell())}
    ghost = [c for c in sorted(inst_cells) if not c.startswith("VIA") and
             layout.cell(c).bbox().empty()]
    for c in ghost[:20]:
        warnings.append(f"KLayout: macro {c} has no geometry (missing from the LEF files?)")

    routing_names = [ly.name for ly in routing]
    cut_below: dict[str, str] = {}  # cut layer -> routing layer below it
    last_routing = None
    for ly in tech.layers:
        if ly.type == "ROUTING":
            last_routing = ly.name
        elif ly.type == "CUT" and last_routing is not None:
            cut_below[ly.name] = last_routing

    # pin shapes per terminal and other copper, on every LEF routing layer -----------------
    pins: dict[tuple[str, str], list[tuple[str, tuple[float, float, float, float]]]] = {}
    blocks: list[tuple[str, object, str]] = []  # (routing layer, shapely geom, label)
    non_manhattan = 0
    for li in layout.layer_indexes():
        lname = layout.get_info(li).name
        base, _, purpose = lname.partition(".")
        if base in cut_below and purpose in ("OBS", "BLK", ""):
            target = cut_below[base]  # via obstruction / special-net cuts: block the metal below
        elif base in routing_names:
            target = base
        else:
            continue
        if purpose in ("LABEL", "LEFLABEL"):
            continue
        it = top.begin_shapes_rec(li)
        while not it.at_end():
            shape = it.shape()
            if shape.is_text():
                it.next()
                continue
            poly = shape.polygon.transformed(it.trans())
            path = it.path()
            inst = path[0].inst() if len(path) else None
            prop = shape.property(1)
            it.next()
            geoms, skew = _shapes(poly, units)
            non_manhattan += skew
            if purpose == "PIN" and base == target:
                if inst is None:
                    key = ("PIN", _key(str(prop)) if prop is not None else "")
                else:
                    iname = inst.property(1)
                    key = (_key(str(iname)), _key(str(prop)) if prop is not None else "")
                pins.setdefault(key, []).extend((target, g.bounds) for g in geoms)
                continue
            if inst is not None and inst.property(1) is not None and purpose == "PIN":
                label = f"{inst.property(1)}/{prop}"
            elif inst is not None and inst.property(1) is not None:
                label = f"{inst.property(1)}/OBS"
            else:
                label = f"{prop if prop is not None else 'DEF'} {purpose or 'wiring'}".strip()
            for g in geoms:
                blocks.append((target, g, label))
    if non_manhattan:
        warnings.append(f"{non_manhattan} non-Manhattan pin/obstacle polygon(s) approximated by "
                        "their trapezoids' bounding boxes (conservative)")

    # nets -------------------------------------------------------------------------------
    special = set(info.special)
    routable: list[tuple[str, list[tuple[str, tuple[str, str]]]]] = []
    skipped: list[str] = []
    used_terms: set[tuple[str, str]] = set()
    n_power = n_single = n_pre = 0
    for dn in info.nets:
        if dn.unsupported:
            warnings.append(f"net {dn.name}: {' '.join('+ ' + u for u in sorted(set(dn.unsupported)))} ignored")
        if dn.use in ("POWER", "GROUND") or dn.name in special:
            skipped.append(dn.name)
            n_power += 1
            continue
        if dn.routed:
            skipped.append(dn.name)
            n_pre += 1
            continue
        terms = []
        for comp, pin in dn.terms:
            if comp == "PIN":
                key = ("PIN", _key(pin))
            elif comp == "*":
                warnings.append(f"net {dn.name}: terminal ( * {pin} ) (all components) ignored")
                continue
            else:
                key = (_key(comp), _key(pin))
            terms.append((f"{comp}/{pin}" if comp != "PIN" else f"PIN {pin}", key))
        if len(terms) < 2:
            skipped.append(dn.name)
            n_single += 1
            continue
        routable.append((dn.name, terms))
    if n_power:
        warnings.append(f"{n_power} power/ground net(s) in NETS not routed: their pins are obstacles")
    if n_single:
        warnings.append(f"{n_single} net(s) with fewer than 2 terminals not routed: their pins are obstacles")
    if n_pre:
        warnings.append(f"{n_pre} net(s) with existing wiring not routed: their wiring and pins are obstacles")

    # which layers to route on ----------------------------------------------------------
    pin_layers = {lay for (_, terms) in routable for (_, key) in terms for lay, _ in pins.get(key, [])}
    lowest = min((routing_names.index(lay) for lay in pin_layers), default=0)
    if layers is None:  # every routing layer of the LEF stack
        chosen = list(routing)
    elif isinstance(layers, int):
        if not 1 <= layers <= len(routing) - lowest:
            raise DesignError("--layers", f"expected 1..{len(routing) - lowest} layers from "
                              f"{routing[lowest].name} up, got {layers}")
        chosen = routing[lowest:lowest + layers]
    else:
        bad = [x for x in layers if x not in routing_names]
        if bad:
            raise DesignError("--layers", f"unknown routing layer(s) {bad}; the LEF has {routing_names}")
        if not layers:
            raise DesignError("--layers", "no routing layer given")
        idx = sorted(set(routing_names.index(x) for x in layers))
        if idx != list(range(idx[0], idx[-1] + 1)):
            raise DesignError("--layers", "the routing layers must be adjacent in the LEF stack")
        chosen = [routing[k] for k in idx]
    chosen_names = [ly.name for ly in chosen]
    for ly in chosen:
        if ly.width <= 0:
            raise DesignError("--lef", f"routing layer {ly.name} has no WIDTH")
        if ly.spacing <= 0:
            raise DesignError("--lef", f"routing layer {ly.name} has no SPACING (or SPACINGTABLE)")
    if wiring not in WIRING_MODES:
        raise DesignError("--wiring", f"expected one of {', '.join(WIRING_MODES)}, got {wiring!r}")
    if wrong_way_cost is not None and (isinstance(wrong_way_cost, bool) or not isinstance(wrong_way_cost, int)
                                       or not 1 <= wrong_way_cost <= 1000):
        raise DesignError("--wrong-way-cost", f"expected an integer in 1..1000, got {wrong_way_cost!r}")

    model_layers = []
    for k, ly in enumerate(chosen):
        direction = {"HORIZONTAL": "horizontal", "VERTICAL": "vertical"}.get(ly.direction)
        if wiring == "octilinear":
            moves = "all"
        elif wrong_way_cost is not None:  # manhattan, the wrong way costed
            moves = "manhattan"
        else:  # manhattan: the preferred direction only (wrong-way banned); no DIRECTION: H and V
            moves = direction or "manhattan"
        table = None
        if ly.spacing_table is not None:
            lengths, widths, rows = ly.spacing_table
            table = SpacingTable(lengths=lengths, widths=widths, spacings=rows)
        eol = EndOfLine(*ly.end_of_line) if ly.end_of_line is not None else None
        model_layers.append(Layer(name=ly.name, gds=(10 * (k + 1), 0), directions=moves, width=ly.width,
                                  spacing=ly.spacing, direction=direction, spacing_table=table,
                                  min_area=ly.min_area or None, end_of_line=eol,
                                  wrong_way_cost=wrong_way_cost if direction is not None else None))
    w = max(ly.width for ly in chosen)  # Rules: the defaults, the widest (read through era_route.tech)
    s = max(ly.spacing for ly in chosen)

    # vias ---------------------------------------------------------------------------------
    cut_between: dict[tuple[str, str], LefLayer] = {}
    below = None
    pending: LefLayer | None = None
    for ly in tech.layers:
        if ly.type == "ROUTING":
            if below is not None and pending is not None:
                cut_between[(below, ly.name)] = pending
            below, pending = ly.name, None
        elif ly.type == "CUT" and pending is None:
            pending = ly
    by_name = {ly.name: ly for ly in tech.layers}
    vias: list[ViaDef] = []
    via_names: list[str] = []
    generated: list[tuple[str, tuple[tuple[str, tuple[float, float, float, float]], ...]]] = []
    patches: list[tuple[int, int, str, tuple[float, float, float, float]]] = []
    taken = {v.name for v in tech.vias} | set(info.via_names)
    for k in range(len(chosen) - 1):
        lo, up = chosen[k], chosen[k + 1]
        cut_layer = cut_between.get((lo.name, up.name))
        cut_spacing = cut_layer.spacing if cut_layer is not None else 0.0
        best = _pick_via(tech, lo, up, cut_layer.name if cut_layer is not None else None)
        if best is None and cut_layer is not None:  # a via through a cut layer named elsewhere
            best = _pick_via(tech, lo, up, None)
        if best is not None:
            name, bottom, cut, top, cname = best
        else:
            rule = _generate_via(tech, lo, up, by_name)
            if rule is None:
                raise DesignError("vias", f"no via joins layers {lo.name} and {up.name} (no VIA and no "
                                  "VIARULE GENERATE between them in the LEF files)")
            rname, bottom, cut, top, cname = rule
            name = rname
            n = 0
            while name in taken:
                n += 1
                name = f"{rname}_{n}"
            taken.add(name)
            generated.append((name, ((lo.name, bottom), (cname, cut), (up.name, top))))
            warnings.append(f"no fixed VIA between {lo.name} and {up.name}: via {name} generated from "
                            f"VIARULE {rname} (cut {_rect_text(cut)}, {lo.name} {_rect_text(bottom)}, "
                            f"{up.name} {_rect_text(top)}); the routed DEF defines it in VIAS")
            if cut_layer is None or cut_layer.name != cname:
                cut_spacing = by_name[cname].spacing if cname in by_name else cut_spacing
        grown = []
        for metal, ly in ((bottom, lo), (top, up)):
            if min(metal[2] - metal[0], metal[3] - metal[1]) < ly.width - 1e-9:
                wide = _widened(metal, ly.width)
                warnings.append(f"via {name}: its {ly.name} metal {_rect_text(metal)} is narrower than the "
                                f"{ly.name} wire width {ly.width:g} um: modelled as {_rect_text(wide)} (the "
                                "wire that lands there covers it); the routed DEF writes the LEF via, "
                                "covered by a wire over the widened rect")
                patches.append((k, 0, ly.name, wide))
                metal = wide
            grown.append(metal)
        bottom, top = grown
        size = 2.0 * max(abs(c) for r in (bottom, top) for c in r)
        # the pair's other fixed vias through the same cut layer, for pin access (a narrow
        # pin may take a via whose metal runs along it where the main one's does not fit)
        alternates = []
        if best is not None:
            seen = {(bottom, cut, top)}
            for aname, ab, acut, at, acname in _fixed_vias(tech, lo, up, cname)[1:MAX_ALTERNATE_VIAS + 1]:
                wb, wt = _widened(ab, lo.width), _widened(at, up.width)
                if (wb, acut, wt) not in seen:
                    seen.add((wb, acut, wt))
                    alternates.append(ViaShape(aname, wb, acut, wt))
                    for real, wide, ly in ((ab, wb, lo), (at, wt, up)):
                        if wide != tuple(round(v, 9) for v in real):
                            patches.append((k, len(alternates), ly.name, wide))
        vias.append(ViaDef(name=f"V{k + 1}_{name}", gds=(10 * (k + 1) + 5, 0), size=size,
                           lower=lo.name, upper=up.name, bottom=bottom, cut=cut, top=top,
                           cut_spacing=cut_spacing, alternates=tuple(alternates)))
        via_names.append(name)

    # grid -------------------------------------------------------------------------------
    die = info.die
    assert die is not None
    if pitch is None:
        pitch_u, ox, oy = _auto_grid(info, chosen, units, die, len(chosen), max_nodes, warnings)
        p = pitch_u / units
    else:
        if not pitch > 0:
            raise DesignError("--pitch", f"the pitch must be > 0, got {pitch}")
        p = pitch
        ox, oy = die[0] + p / 2.0, die[1] + p / 2.0
        ox, oy = _origin_from_tracks(info, chosen, p, die, units, (ox, oy))
    fine = any(ly.width + ly.spacing > p * (1.0 + 1e-9) for ly in chosen)

    # pins, obstacles --------------------------------------------------------------------
    mapped: dict[tuple[str, str], list[str]] = {}  # (pin layer, routed layer it is mapped to) -> terminals
    nets: list[Net] = []
    for name, terms in routable:
        npins = []
        for label, key in terms:
            shapes = [(lay, r) for lay, r in pins.get(key, []) if lay in chosen_names]
            if not shapes and pins.get(key):  # only on layers not routed: onto the nearest routed layer
                shapes = []
                for lay, r in pins[key]:
                    onto = _nearest_layer(routing_names.index(lay), chosen, routing_names)
                    mapped.setdefault((lay, onto), []).append(f"{name}/{label}")
                    shapes.append((onto, r))
            if not shapes:
                warnings.append(f"net {name} not routed: terminal {label} has no pin shapes")
                skipped.append(name)
                npins = []
                break
            npins.append(_pin(shapes, f"{name}/{label}", chosen_names))
        if npins:
            used_terms.update(key for _, key in terms)
            nets.append(Net(name=name, pins=tuple(npins), path=f"NETS {name}"))
    for (lay, onto), labels in sorted(mapped.items()):
        warnings.append(f"{len(labels)} terminal(s) with pin shapes only on {lay}, which is not routed, are "
                        f"mapped onto {onto} (a pin-access via stack is assumed, not drawn): "
                        f"{', '.join(labels[:5])}{' ...' if len(labels) > 5 else ''}")

    obstacles: list[Obstacle] = []
    for lay, g, label in blocks:
        if lay in chosen_names:
            obstacles.append(Obstacle(polygon=g, layer=lay, path=label))
    for key in sorted(pins):
        if key in used_terms:
            continue
        for lay, r in pins[key]:
            if lay in chosen_names:
                obstacles.append(Obstacle(polygon=box(*r), layer=lay, path=f"{key[0]}/{key[1]} (pin)"))

    grid_kw = {"fine": fine} if "fine" in getattr(GridSpec, "__dataclass_fields__", {}) else {}
    design = ImportedDesign(
        name=_design_name(info.design or Path(dpath).stem),
        units="um",
        die=die,
        grid=GridSpec(pitch=p, origin=(ox, oy), **grid_kw),
        rules=Rules(wire_width=w, spacing=s, via_cost=via_cost),
        layers=tuple(model_layers),
        vias=tuple(vias),
        obstacles=tuple(obstacles),
        nets=tuple(nets),
        source=dpath,
        imported=DefSource(def_path=dpath, lef_paths=tuple(lpaths), text=text, units=units,
                           via_names=tuple(via_names), skipped_nets=tuple(skipped),
                           warnings=tuple(warnings), generated_vias=tuple(generated),
                           via_patches=tuple(patches),
                           wiring=wiring, fine=fine),
    )
    return design


def _rect_text(r) -> str:
    return "(" + " ".join(f"{v:g}" for v in r) + ")"


def _nearest_layer(index: int, chosen, routing_names: list[str]) -> str:
    """The routed layer nearest (in the LEF stack) to the layer at `index`; below wins a tie."""
    return min(chosen, key=lambda ly: (abs(routing_names.index(ly.name) - index),
                                       routing_names.index(ly.name))).name


def _widened(r, width: float) -> tuple[float, float, float, float]:
    """Rectangle r grown about its centre to at least `width` on both sides."""
    out = list(r)
    for a, b in ((0, 2), (1, 3)):
        short = width - (out[b] - out[a])
        if short > 1e-12:
            out[a] -= short / 2.0
            out[b] += short / 2.0
    return tuple(round(v, 9) for v in out)  # type: ignore[return-value]


def _bbox(rects) -> tuple[float, float, float, float]:
    return (min(r[0] for r in rects), min(r[1] for r in rects), max(r[2] for r in rects), max(r[3] for r in rects))


def _along(r, direction: str) -> bool:
    """Whether rectangle r is elongated along the preferred `direction` (or square)."""
    w, h = r[2] - r[0], r[3] - r[1]
    if direction == "HORIZONTAL":
        return w >= h - 1e-12
    if direction == "VERTICAL":
        return h >= w - 1e-12
    return True


def _via_key(default: bool, bottom, top, lo: LefLayer, up: LefLayer, name: str):
    """Sort key of a via candidate: metal at least the wire widths first, then DEFAULT, then
    the smallest metal area (both layers), then metal along each layer's preferred
    direction, then the smallest extent, then the name."""
    def area(r):
        return (r[2] - r[0]) * (r[3] - r[1])

    fits = all(min(r[2] - r[0], r[3] - r[1]) >= ly.width - 1e-9 for r, ly in ((bottom, lo), (top, up)))
    along = _along(bottom, lo.direction) + _along(top, up.direction)
    extent = max(abs(c) for r in (bottom, top) for c in r)
    return (not fits, not default, round(area(bottom) + area(top), 9), -along, round(extent, 9), name)


def _pick_via(tech: LefTech, lo: LefLayer, up: LefLayer, cut_layer: str | None):
    """The fixed LEF via joining `lo` and `up` the router uses, as (name, bottom, cut, top,
    cut layer) with each rectangle the bounding box of the via's shapes on that layer (see
    `_via_key` for the choice); None if the LEF has none."""
    got = _fixed_vias(tech, lo, up, cut_layer)
    return got[0] if got else None


def _fixed_vias(tech: LefTech, lo: LefLayer, up: LefLayer, cut_layer: str | None) -> list[tuple]:
    """Every fixed LEF via joining `lo` and `up` (through `cut_layer` if given) whose metal
    covers its origin, as for `_pick_via`, best first (`_via_key`)."""
    found = []
    for v in tech.vias:
        lays = {lay for lay, _ in v.rects}
        if v.generated or not ({lo.name, up.name} <= lays) or len(lays - {lo.name, up.name}) != 1:
            continue
        (cname,) = lays - {lo.name, up.name}
        if cut_layer is not None and cname != cut_layer:
            continue
        bottom = _bbox([r for lay, r in v.rects if lay == lo.name])
        top = _bbox([r for lay, r in v.rects if lay == up.name])
        cut = _bbox([r for lay, r in v.rects if lay == cname])
        if not all(r[0] <= 1e-9 and r[1] <= 1e-9 and r[2] >= -1e-9 and r[3] >= -1e-9 for r in (bottom, top)):
            continue  # metal not over the via origin: the wires could not meet it there
        found.append((_via_key(v.default, bottom, top, lo, up, v.name), (v.name, bottom, cut, top, cname)))
    return [v for _, v in sorted(found)]


def _generate_via(tech: LefTech, lo: LefLayer, up: LefLayer, by_name: dict[str, LefLayer]):
    """A single-cut via from a VIARULE GENERATE joining `lo` and `up`: the rule's cut, each
    metal the cut grown by the rule's enclosure (its larger overhang along the layer's
    preferred direction) and at least the layer's wire width wide. (rule name, bottom, cut,
    top, cut layer) of the best rule by `_via_key`, or None."""
    best = None
    for rule in tech.rules:
        metals = {m[0]: m for m in rule.metals}
        if set(metals) != {lo.name, up.name}:
            continue
        c = rule.cut
        rects = []
        for ly in (lo, up):
            _, (a, b), rdir = metals[ly.name]
            if rdir:  # LEF 5.5 form: a = OVERHANG along the rule's DIRECTION, b across it
                ex, ey = (a, b) if rdir == "HORIZONTAL" else (b, a)
            elif ly.direction == "VERTICAL":
                ex, ey = min(a, b), max(a, b)
            elif ly.direction == "HORIZONTAL":
                ex, ey = max(a, b), min(a, b)
            else:
                ex, ey = a, b
            rects.append(_widened((c[0] - ex, c[1] - ey, c[2] + ex, c[3] + ey), ly.width))
        key = _via_key(rule.default, rects[0], rects[1], lo, up, rule.name)
        if best is None or key < best[0]:
            best = (key, (rule.name, rects[0], c, rects[1], rule.cut_layer))
    return None if best is None else best[1]


def _design_name(name: str) -> str:
    out = re.sub(r"[^A-Za-z0-9_.-]", "_", name).lstrip(".-")
    return out[:128] or "design"


def _shapes(poly, units: int) -> tuple[list, int]:
    """A KLayout polygon (DEF units) as shapely boxes in um; (boxes, 1 if approximated)."""
    if poly.is_box():
        b = poly.bbox()
        return [box(b.left / units, b.bottom / units, b.right / units, b.top / units)], 0
    if poly.area() == 0:
        return [], 0
    import klayout.db as db

    out = []
    skew = 0
    for t in poly.decompose_trapezoids(db.Polygon.TD_htrapezoids if hasattr(db.Polygon, "TD_htrapezoids") else 1):
        if t.is_box():
            b = t.bbox()
        else:
            b = t.bbox()
            skew = 1
        if b.width() > 0 and b.height() > 0:
            out.append(box(b.left / units, b.bottom / units, b.right / units, b.top / units))
    return out, skew


def _pin(shapes: list, path: str, layer_order: list[str]) -> Pin:
    """A model pin: the main rect is the largest shape on the lowest layer; all shapes kept."""
    uniq = sorted(set(shapes), key=lambda lr: (layer_order.index(lr[0]), lr[1]))
    low = layer_order.index(uniq[0][0])
    main = max((r for lay, r in uniq if layer_order.index(lay) == low),
               key=lambda r: ((r[2] - r[0]) * (r[3] - r[1]), r))
    return Pin(layer=layer_order[low], rect=main, path=path, shapes=tuple(uniq))


def _steps(info: DefInfo, chosen, units: int, only: str | None = None):
    """(axis, start, step) in DEF units of the TRACKS of the chosen layers (or of `only`)."""
    names = {only} if only is not None else {ly.name for ly in chosen}
    out = []
    for axis, start, count, step, lays in info.tracks:
        if step > 0 and (not lays or names & set(lays)):
            out.append((axis.upper(), int(round(start)), int(round(step))))
    return out


def _auto_grid(info: DefInfo, chosen, units: int, die, n_layers: int,
               max_nodes: int, warnings: list[str]) -> tuple[int, float, float]:
    """(pitch in DEF units, origin x, origin y).

    w, s: the lowest routed layer's (the pin layer's) width and spacing. The gcd of the
    TRACKS steps (a node on every track of every layer) if that is at least (w + s) / 4;
    else the smallest divisor of the pin layer's track step (its tracks across its preferred
    direction, which its pins are centred on) that is at least (w + s) / 2, origin on those
    tracks. Doubled until the grid has at most `max_nodes` nodes."""
    steps = _steps(info, chosen, units)
    w, s = chosen[0].width, chosen[0].spacing
    target = (w + s) / 2.0 * units
    every = math.gcd(*[st for _, _, st in steps]) if steps else 0  # a node on every track
    pin_axis = {"HORIZONTAL": "Y", "VERTICAL": "X"}.get(chosen[0].direction)
    own = [t for t in _steps(info, chosen, units, chosen[0].name) if t[0] == pin_axis]
    if own:
        base = min(own, key=lambda t: (t[2], t[1]))
    elif steps:
        base = min(steps, key=lambda t: (t[2], t[0], t[1]))
    else:
        pitch0 = [ly.pitch for ly in chosen if ly.pitch > 0]
        step = int(round(min(pitch0) * units)) if pitch0 else int(round(2 * target))
        base = ("X", int(round(die[0] * units)), step)
        warnings.append("DEF: no TRACKS for the routed layers: the grid follows the LEF PITCH")
    if every >= target / 2.0 - 1e-9:
        pitch_u = every
    else:  # a node on every track would be too fine to be worth its memory
        pitch_u = next((d for d in range(1, base[2] + 1) if base[2] % d == 0 and d >= target - 1e-9),
                       base[2])
    first = pitch_u
    while _nodes(die, pitch_u / units, n_layers) > max_nodes:
        pitch_u *= 2
    if pitch_u != first:
        warnings.append(f"grid pitch coarsened from {first / units:g} to {pitch_u / units:g} um to "
                        f"stay within {max_nodes} nodes ({n_layers} layers)")
    p = pitch_u / units
    origin = [die[0] + p / 2.0, die[1] + p / 2.0]
    for k, axis in enumerate(("X", "Y")):
        cands = [t for t in steps if t[0] == axis]
        if axis == base[0]:
            cands = [base]
        if cands:
            start = min(cands, key=lambda t: (t[2], t[1]))[1]
            origin[k] = _first_node(start, pitch_u, die[k], units)
    return pitch_u, origin[0], origin[1]


def _first_node(start_u: int, pitch_u: int, lo: float, units: int) -> float:
    """The first grid line start + k * pitch (k any integer) at or above `lo` (um)."""
    lo_u = int(math.ceil(lo * units - 1e-6))
    k = -((start_u - lo_u) // pitch_u)  # smallest k with start + k * pitch >= lo
    return (start_u + k * pitch_u) / units


def _origin_from_tracks(info, chosen, p, die, units, default):
    """Origin for a user-given pitch: on the smallest-step tracks per axis if they fit it."""
    steps = _steps(info, chosen, units)
    origin = list(default)
    pu = p * units
    if abs(pu - round(pu)) > 1e-6:
        return origin[0], origin[1]
    for k, axis in enumerate(("X", "Y")):
        cands = [t for t in steps if t[0] == axis]
        if cands:
            start = min(cands, key=lambda t: (t[2], t[1]))[1]
            origin[k] = _first_node(start, int(round(pu)), die[k], units)
    return origin[0], origin[1]


def _nodes(die, p: float, n_layers: int) -> float:
    return n_layers * ((die[2] - die[0]) / p + 1.0) * ((die[3] - die[1]) / p + 1.0)
