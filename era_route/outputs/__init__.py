"""Output writers: GDS, LEF/DEF, SVG and the JSON report; all write atomically.

`write_all(result, out_dir)` writes `<name>.gds`, `<name>.def` + `<name>.lef`,
`<name>.report.json` + `<name>.timings.json` and `<name>.svg` (name = design name,
characters other than letters, digits, '_', '-', '.' replaced by '_') and returns them by
format.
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
from .report import format_table, print_summary, report_dict, timings_dict, write_report, write_timings
from .svg import write_svg

__all__ = [
    "FORMATS",
    "atomic_path",
    "atomic_write",
    "format_table",
    "print_summary",
    "report_dict",
    "timings_dict",
    "write_all",
    "write_def",
    "write_gds",
    "write_lef",
    "write_report",
    "write_routed_def",
    "write_svg",
    "write_timings",
]

FORMATS = ("gds", "def", "json", "svg")


def write_all(
    result: RoutingResult,
    out_dir: str | os.PathLike[str],
    formats: tuple[str, ...] | list[str] = FORMATS,
) -> dict[str, Path]:
    """Write the chosen formats into `out_dir` (created if needed).

    Returns {format: path}; "def" also yields "lef" (the DEF needs its LEF), "json" also
    "timings" (the wall-clock times, kept out of the reproducible report).
    Unknown formats raise ValueError before anything is written.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ValueError(f"unknown output format(s) {unknown}; choose from {list(FORMATS)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = re.sub(r"[^\w.\-]+", "_", result.design.name).strip(".") or "design"
    written: dict[str, Path] = {}
    for fmt in FORMATS:  # fixed order, whatever order the caller gave
        if fmt not in formats:
            continue
        if fmt == "gds":
            written["gds"] = write_gds(result, out / f"{name}.gds")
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
    return written
