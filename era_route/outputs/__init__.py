"""Output writers: GDS, LEF/DEF, SVG and the JSON report; all write atomically.

`write_all(result, out_dir)` writes `<name>.gds` + `<name>.lyp` (KLayout layer properties),
`<name>.def` + `<name>.lef`, `<name>.report.json` + `<name>.timings.json`, `<name>.svg` and,
when asked (`png`, or with `svg` for a design of more than `PNG_AUTO_NETS` nets), `<name>.png`
drawn by KLayout, and with the DEF the global route's `<name>.guide` when one ran (name = design name, characters other than letters, digits, '_', '-', '.'
replaced by '_') and returns them by format.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..result import RoutingResult
from .atomic import atomic_path, atomic_write
from .def_lef import write_def, write_lef
from .def_routed import write_routed_def
from .gds import write_gds
from .klayout_view import lyp_text, write_lyp, write_png
from .report import format_table, print_summary, report_dict, timings_dict, write_report, write_timings
from .svg import write_svg

__all__ = [
    "DEFAULT_FORMATS",
    "FORMATS",
    "atomic_path",
    "atomic_write",
    "format_table",
    "lyp_text",
    "print_summary",
    "report_dict",
    "timings_dict",
    "write_all",
    "write_def",
    "write_gds",
    "write_lef",
    "write_lyp",
    "write_png",
    "write_report",
    "write_routed_def",
    "write_svg",
    "write_timings",
]

FORMATS = ("gds", "def", "json", "svg", "png")
DEFAULT_FORMATS = ("gds", "def", "json", "svg")
PNG_AUTO_NETS = 5000  # with svg, a design of more nets also gets the (lighter) png


def write_all(
    result: RoutingResult,
    out_dir: str | os.PathLike[str],
    formats: tuple[str, ...] | list[str] = DEFAULT_FORMATS,
) -> dict[str, Path]:
    """Write the chosen formats into `out_dir` (created if needed).

    Returns {format: path}; "gds" also yields "lyp" (its KLayout layer properties), "def"
    also "lef" (the DEF needs its LEF), "json" also "timings" (the wall-clock times, kept
    out of the reproducible report).
    Unknown formats raise ValueError before anything is written.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ValueError(f"unknown output format(s) {unknown}; choose from {list(FORMATS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = re.sub(r"[^\w.\-]+", "_", result.design.name).strip(".") or "design"
    written: dict[str, Path] = {}
    wanted = set(formats)
    if "svg" in wanted and len(result.design.nets) > PNG_AUTO_NETS:
        wanted.add("png")
    for fmt in FORMATS:  # fixed order, whatever order the caller gave
        if fmt not in wanted:
            continue
        if fmt == "gds":
            written["gds"] = write_gds(result, out / f"{name}.gds")
            written["lyp"] = write_lyp(result.design, out / f"{name}.lyp")
        elif fmt == "def" and getattr(result.design, "imported", None) is not None:
            # a design read from LEF/DEF: the input DEF plus the wiring (read it with the input LEFs)
            written["def"] = write_routed_def(result, out / f"{name}.def")
        elif fmt == "def":
            written["lef"] = write_lef(result.design, out / f"{name}.lef")
            written["def"] = write_def(result, out / f"{name}.def")
        elif fmt == "json":
            written["json"] = write_report(result, out / f"{name}.report.json")
            written["timings"] = write_timings(result, out / f"{name}.timings.json")
        elif fmt == "svg":
            written["svg"] = write_svg(result, out / f"{name}.svg")
        elif fmt == "png":
            written["png"] = write_png(result, out / f"{name}.png")
    if result.guides is not None and "def" in wanted:  # the global route, as route guides (ISPD 2018)
        from ..guides import write_guides

        written["guide"] = write_guides(out / f"{name}.guide", result.design, result.guides)
    return written
