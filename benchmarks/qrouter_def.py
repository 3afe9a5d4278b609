"""A qrouter-1.4-readable copy of a placed DEF 5.8 (and LEF), for benchmarks/bench_real.py only.

Debian's qrouter 1.4.71 reads DEF 5.6-style input. Fed the OpenROAD / ISPD DEF 5.8 files of
../shared/designs-real as they are, its log shows (gcd_sky130, read_def):

* ``Only one TRACKS line per layer allowed; last one is used``: these DEFs give TRACKS X *and* Y
  for every layer, and qrouter keeps the last, which is often the non-preferred one.
* ``Unknown via property "VIARULE" / "CUTSIZE" / ...``: VIARULE-generated vias in VIAS come out
  with no geometry.
* ``Unknown pin property "PORT" in PINS definition``.
* ``Unknown layer type "SHAPE" for NEW route`` / ``Route has via name "STRIPE" but no points!``:
  every special-wiring segment with ``+ SHAPE`` is lost, so the power grid is not an obstruction.
* Its DEF writer copies the input NETS statements line by line and inserts the routes after the
  terminals; one-line statements (``- n ( a A ) ( b Y ) + USE SIGNAL ;``) come out malformed or
  without routes.

``rewrite_def`` changes only that syntax; components, pins, nets, die, rows, special wiring
geometry and connectivity stay as they are:

1. TRACKS: per layer only the statement across the layer's LEF preferred direction (``TRACKS Y``
   for a horizontal layer, ``TRACKS X`` for a vertical one), written where the layer's first
   TRACKS line was; the other is dropped (qrouter would drop one anyway, the wrong one).
2. VIAS: a ``+ VIARULE`` via is expanded to the ``+ RECT`` form the DEF 5.8 rules give it
   (CUTSIZE / CUTSPACING / ROWCOL cut array centred on the origin, plus ORIGIN and OFFSET,
   bottom and top metal = the array enclosed by ENCLOSURE); PATTERN is refused (none here).
3. PINS: the ``+ PORT`` keyword is dropped; the LAYER / PLACED / FIXED lines of the (single)
   port stay. The ``+ SPECIAL`` flag of power pins (``Unknown pin property "SPECIAL"``) is
   dropped too; the pin keeps its ``+ USE POWER / GROUND``.
4. SPECIALNETS: ``+ SHAPE <type>`` is dropped from the wiring (the shape type is only a label).
5. NETS: one terminal per line, the ``+`` properties on a line of their own.

Left as they are, because qrouter reads past them without losing anything it routes with:
ROW and GCELLGRID lines, the ``+ USE`` of nets, LEF keywords it skips with a warning
(``ANTENNADIFFSIDEAREARATIO``, ``MINENCLOSEDAREA``), duplicate LEF vias, and in sky130hd
(uart_i2c_usb_top) the nwell / pwell port shapes of the VPB / VNB body pins ("Don't know how
to parse layer"): not routing layers. What the copy cannot fix is qrouter 1.4.71's one uniform
grid: on gcd the met3 tracks (offset 0.37, step 0.74 um) lie half a grid step off the met1
rows (0.185 + 0.37 k) the grid is built on, so most met3 IO pins have no grid point inside
them and fail; that is qrouter's model, not syntax, and stays.

``python benchmarks/qrouter_def.py DEF --lef LEF ...`` writes the copy to a temporary folder
and compares it with the original as KLayout reads both (``compare_copy``: per-layer XOR of
cells, pins, special wiring and vias, the instance count, every net's terminals); all five
designs come out identical.

``rewrite_lef_pitch`` writes a router-only LEF copy with some layers' PITCH changed (the README's
ispd18_test1 "run B": qrouter takes the smallest X and smallest Y pitch over all layers as its
single grid, so Metal1..Metal8 get ``PITCH 0.2 0.19`` to land that grid on the DEF tracks).
"""

from __future__ import annotations

import re
from pathlib import Path

_TOK = re.compile(r'"[^"]*"|;|[^\s;]+')


def lef_directions(lef_texts: list[str]) -> dict[str, str]:
    """Routing layer name -> "HORIZONTAL" / "VERTICAL", from the LEF LAYER blocks."""
    out: dict[str, str] = {}
    for text in lef_texts:
        for m in re.finditer(r"^\s*LAYER\s+(\S+)\s*$(.*?)^\s*END\s+\1\s*$", text, re.MULTILINE | re.DOTALL):
            body = m.group(2)
            if re.search(r"^\s*TYPE\s+ROUTING\b", body, re.MULTILINE):
                d = re.search(r"^\s*DIRECTION\s+(HORIZONTAL|VERTICAL)\b", body, re.MULTILINE)
                if d:
                    out[m.group(1)] = d.group(1)
    return out


def _section(text: str, name: str) -> tuple[int, int] | None:
    """(start, end) character span of the body of section NAME (after 'NAME n ;', before 'END NAME')."""
    m = re.search(rf"^[ \t]*{name}\s+\d+\s*;[^\n]*\n", text, re.MULTILINE)
    if m is None:
        return None
    e = re.search(rf"^[ \t]*END\s+{name}\b", text[m.end():], re.MULTILINE)
    if e is None:
        raise ValueError(f"DEF: {name} section has no END {name}")
    return m.end(), m.end() + e.start()


def _statements(body: str) -> list[list[str]]:
    toks = [t for line in body.splitlines() for t in _TOK.findall(line.split("#", 1)[0])]
    items, cur = [], []
    for t in toks:
        if t == ";":
            if cur:
                items.append(cur)
            cur = []
        else:
            cur.append(t)
    if cur:
        raise ValueError(f"DEF: statement without ';': {' '.join(cur[:8])} ...")
    return items


def _replace_section(text: str, name: str, fn) -> tuple[str, int]:
    span = _section(text, name)
    if span is None:
        return text, 0
    body, changed = fn(_statements(text[span[0]:span[1]]))
    return text[:span[0]] + body + text[span[1]:], changed


def _props(st: list[str]) -> dict[str, list[str]]:
    """'+ KEY v v ...' groups of a VIAS statement (upper-case key -> values)."""
    out: dict[str, list[str]] = {}
    k = 2
    while k < len(st):
        if st[k] == "+" and k + 1 < len(st):
            key, j = st[k + 1].upper(), k + 2
            while j < len(st) and st[j] != "+":
                j += 1
            out[key] = st[k + 2:j]
            k = j
        else:
            k += 1
    return out


def viarule_rects(p: dict[str, list[str]]) -> list[tuple[str, int, int, int, int]]:
    """The (layer, x1, y1, x2, y2) rectangles of a DEF 5.8 VIARULE-form via, in DEF units."""
    if "PATTERN" in p:
        raise ValueError("DEF VIAS: VIARULE via with PATTERN is not supported")
    cx, cy = (int(v) for v in p["CUTSIZE"])
    bot, cut, top = p["LAYERS"]
    sx, sy = (int(v) for v in p["CUTSPACING"])
    ebx, eby, etx, ety = (int(v) for v in p["ENCLOSURE"])
    rows, cols = (int(v) for v in p.get("ROWCOL", ["1", "1"]))
    ox, oy = (int(v) for v in p.get("ORIGIN", ["0", "0"]))
    obx, oby, otx, oty = (int(v) for v in p.get("OFFSET", ["0", "0", "0", "0"]))
    w, h = cols * cx + (cols - 1) * sx, rows * cy + (rows - 1) * sy
    x0, y0 = ox - w // 2, oy - h // 2  # DEF units are integers; the arrays here are even-sized
    rects = [(bot, x0 - ebx + obx, y0 - eby + oby, x0 + w + ebx + obx, y0 + h + eby + oby)]
    for r in range(rows):
        for c in range(cols):
            x, y = x0 + c * (cx + sx), y0 + r * (cy + sy)
            rects.append((cut, x, y, x + cx, y + cy))
    rects.append((top, x0 - etx + otx, y0 - ety + oty, x0 + w + etx + otx, y0 + h + ety + oty))
    return rects


def _rewrite_vias(items: list[list[str]]) -> tuple[str, int]:
    lines, n = [], 0
    for st in items:
        p = _props(st)
        if "VIARULE" in p:
            n += 1
            rects = " ".join(f"+ RECT {ly} ( {a} {b} ) ( {c} {d} )" for ly, a, b, c, d in viarule_rects(p))
            lines.append(f"    - {st[1]} {rects} ;")
        else:
            lines.append("    " + " ".join(st) + " ;")
    return "\n".join(lines) + "\n", n


def _drop_pairs(st: list[str], key: str, width: int) -> tuple[list[str], int]:
    """Remove every '+ KEY' (and the width-1 tokens after KEY) from a statement."""
    out, k, n = [], 0, 0
    while k < len(st):
        if st[k] == "+" and k + 1 < len(st) and st[k + 1].upper() == key:
            k += 1 + width
            n += 1
            continue
        out.append(st[k])
        k += 1
    return out, n


def _lines(st: list[str]) -> str:
    """A statement written back one '+' / 'NEW' clause per line."""
    parts, cur = [], []
    for t in st:
        if (t == "+" or t.upper() == "NEW") and cur and cur != ["+"]:
            parts.append(" ".join(cur))
            cur = []
        cur.append(t)
    parts.append(" ".join(cur))
    return "    " + parts[0] + "".join("\n      " + p for p in parts[1:]) + " ;"


def _rewrite_pins(items: list[list[str]]) -> tuple[str, int]:
    out, n = [], 0
    for st in items:
        if sum(1 for i, t in enumerate(st) if t.upper() == "PORT" and i and st[i - 1] == "+") > 1:
            raise ValueError(f"DEF PINS: pin {st[1]} has several PORTs (qrouter 1.4 reads one)")
        st, k = _drop_pairs(st, "PORT", 1)
        st, _ = _drop_pairs(st, "SPECIAL", 1)
        n += k
        out.append(_lines(st))
    return "\n".join(out) + "\n", n


def _rewrite_specialnets(items: list[list[str]]) -> tuple[str, int]:
    out, n = [], 0
    for st in items:
        st, k = _drop_pairs(st, "SHAPE", 2)
        n += k
        out.append(_lines(st))
    return "\n".join(out) + "\n", n


def _rewrite_nets(items: list[list[str]]) -> tuple[str, int]:
    out = []
    for st in items:
        lines, k = [f"- {st[1]}"], 2
        while k < len(st) and st[k] == "(":
            j = st.index(")", k)
            lines.append("  " + " ".join(st[k:j + 1]))
            k = j + 1
        if k < len(st):
            lines.append("  " + " ".join(st[k:]))
        out.append("\n".join(lines) + " ;")
    return "\n".join(out) + "\n", len(items)


def _rewrite_tracks(text: str, directions: dict[str, str]) -> tuple[str, int]:
    pat = re.compile(r"^[ \t]*TRACKS\s+([XY])\s+.*?\bLAYER\s+(\S+)\s*;[^\n]*\n", re.MULTILINE)
    by_layer: dict[str, dict[str, str]] = {}
    for m in pat.finditer(text):
        by_layer.setdefault(m.group(2), {})[m.group(1)] = m.group(0)
    seen: set[str] = set()
    dropped = 0

    def keep(m: re.Match) -> str:
        nonlocal dropped
        layer = m.group(2)
        if layer in seen:
            dropped += 1
            return ""
        seen.add(layer)
        axis = "Y" if directions.get(layer) == "HORIZONTAL" else "X"
        return by_layer[layer].get(axis, m.group(0))

    return pat.sub(keep, text), dropped


def rewrite_def(def_text: str, lef_texts: list[str]) -> tuple[str, dict[str, int]]:
    """The qrouter-1.4-readable DEF text and how many of each change were made (see the module doc)."""
    directions = lef_directions(lef_texts)
    counts: dict[str, int] = {}
    text, counts["tracks_dropped"] = _rewrite_tracks(def_text, directions)
    text, counts["viarule_vias_expanded"] = _replace_section(text, "VIAS", _rewrite_vias)
    text, counts["pin_ports_dropped"] = _replace_section(text, "PINS", _rewrite_pins)
    text, counts["special_shapes_dropped"] = _replace_section(text, "SPECIALNETS", _rewrite_specialnets)
    text, counts["nets_rewritten"] = _replace_section(text, "NETS", _rewrite_nets)
    return text, counts


def rewrite_lef_pitch(lef_text: str, pitches: dict[str, tuple[float, float]]) -> str:
    """The LEF text with the PITCH line of each named LAYER replaced by 'PITCH x y'."""
    def fix(m: re.Match) -> str:
        name = m.group(1)
        if name not in pitches:
            return m.group(0)
        x, y = pitches[name]
        return re.sub(r"^(\s*)PITCH\b[^;]*;", rf"\g<1>PITCH {x:g} {y:g} ;", m.group(0), count=1, flags=re.MULTILINE)

    return re.sub(r"^\s*LAYER\s+(\S+)\s*$.*?^\s*END\s+\1\s*$", fix, lef_text, flags=re.MULTILINE | re.DOTALL)


def write_qrouter_copy(def_path: Path, lef_paths: list[Path], work: Path,
                       pitches: dict[str, tuple[float, float]] | None = None) -> tuple[Path, list[Path], dict[str, int]]:
    """Write the rewritten DEF (and LEF copies) into WORK; return their paths and the change counts."""
    lef_texts = [p.read_text() for p in lef_paths]
    text, counts = rewrite_def(def_path.read_text(), lef_texts)
    out_def = work / (def_path.stem + "_qr_in.def")
    out_def.write_text(text)
    out_lefs = []
    for p, t in zip(lef_paths, lef_texts):
        if pitches:
            t = rewrite_lef_pitch(t, pitches)
        q = work / p.name
        q.write_text(t)
        out_lefs.append(q)
    return out_def, out_lefs, counts


def _klayout_regions(def_path: Path, lef_paths: list[Path], units: int) -> tuple[dict[str, object], int]:
    """Flattened geometry per KLayout layer name, and the number of instances, as KLayout reads the DEF."""
    import klayout.db as db

    opt = db.LoadLayoutOptions()
    cfg = opt.lefdef_config
    cfg.read_lef_with_def = False
    cfg.lef_files = [str(p.resolve()) for p in lef_paths]
    cfg.macro_resolution_mode = 1
    cfg.dbu = 1.0 / units
    opt.lefdef_config = cfg
    layout = db.Layout()
    layout.read(str(def_path), opt)
    top = layout.top_cell()
    regions = {}
    for li in layout.layer_indexes():
        info = layout.get_info(li)
        r = db.Region(top.begin_shapes_rec(li))
        r.merge()
        regions[info.name or f"{info.layer}/{info.datatype}"] = r
    return regions, top.child_instances()


def _net_terminals(text: str) -> dict[str, list[tuple[str, ...]]]:
    span = _section(text, "NETS")
    out = {}
    for st in _statements(text[span[0]:span[1]]) if span else []:
        terms, k = [], 2
        while k < len(st) and st[k] == "(":
            j = st.index(")", k)
            terms.append(tuple(st[k + 1:j]))
            k = j + 1
        out[st[1]] = sorted(terms)
    return out


def compare_copy(orig_def: Path, copy_def: Path, lef_paths: list[Path]) -> list[str]:
    """Differences between the original DEF and its qrouter copy as KLayout reads both (geometry
    per layer: cells, pins, special wiring, vias; instance count) plus the nets' terminals; []
    when they are the same design. The dropped TRACKS lines are not geometry and not compared."""
    a, b = orig_def.read_text(), copy_def.read_text()
    m = re.search(r"UNITS\s+DISTANCE\s+MICRONS\s+(\d+)", a)
    units = int(m.group(1)) if m else 1000
    diffs = []
    if _net_terminals(a) != _net_terminals(b):
        diffs.append("NETS: the terminals differ")
    ra, na = _klayout_regions(orig_def, lef_paths, units)
    rb, nb = _klayout_regions(copy_def, lef_paths, units)
    if na != nb:
        diffs.append(f"instances: {na} in the original, {nb} in the copy")
    for name in sorted(set(ra) | set(rb)):
        if name not in ra or name not in rb:
            if not (ra.get(name) or rb.get(name)).is_empty():
                diffs.append(f"layer {name}: only in the {'copy' if name not in ra else 'original'}")
            continue
        x = ra[name] ^ rb[name]
        if not x.is_empty():
            diffs.append(f"layer {name}: XOR area {x.area() / units ** 2:g} um^2 ({x.count()} polygons)")
    return diffs


if __name__ == "__main__":
    import argparse
    import sys
    import tempfile

    ap = argparse.ArgumentParser(description="Write the qrouter copy of a DEF into a temporary folder and "
                                             "compare it with the original through KLayout.")
    ap.add_argument("def_path", type=Path)
    ap.add_argument("--lef", type=Path, action="append", required=True)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        copy, _, counts = write_qrouter_copy(args.def_path, args.lef, Path(tmp))
        diffs = compare_copy(args.def_path, copy, args.lef)
    print(f"{args.def_path.name}: changes {counts}")
    print("\n".join(diffs) if diffs else "same geometry, instances and net terminals as the original")
    sys.exit(1 if diffs else 0)
