"""The checker's verdict as a KLayout report database (`.lyrdb`), for KLayout's marker browser.

`write_rdb(report, path)` writes one category per violation kind (`check.KINDS`, all of them,
empty or not) and one item per violation: its marker boxes in um (a short's or a spacing
violation's place, an open's unconnected pin groups, an off-die piece's extent, ...), its
one-line description as a text value and its nets in the item's comment. Open it with
``klayout layout.gds -m layout.gds.lyrdb -l layout.lyp``. The file is deterministic and
written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

from .check import KINDS, CheckReport
from .outputs.atomic import atomic_path

__all__ = ["write_rdb", "CATEGORY_TEXT"]

CATEGORY_TEXT = {
    "shorts": "copper of two nets touching (one layer, or through a cut)",
    "spacing": "copper of different nets, or copper and an obstacle, closer than the layer's spacing",
    "opens": "pins of a net not connected by its wires and vias (boxes: each unconnected group)",
    "off_die": "routed copper outside the die",
    "width": "copper narrower than its layer's width",
    "enclosure": "via cut not covered by its net's metal on one of its layers",
    "cut_spacing": "cuts of one via layer closer than its cut spacing",
    "min_area": "a piece of one net's merged copper on one layer smaller than the layer's AREA",
    "end_of_line": "foreign copper or an obstacle in front of a line end closer than the layer's end-of-line spacing",
    "unknown": "shapes without a net name (GDS property 1)",
    "malformed": "the layout breaks the conventions the checker reads it by",
}


def write_rdb(report: CheckReport, path: str | os.PathLike[str], cell: str | None = None,
              source: str = "") -> Path:
    """Write `report` as a KLayout report database at `path`; returns the path.

    cell: the layout cell the markers belong to [default: the cell the check read];
    source: the checked layout's file name, recorded as the database's original file.
    """
    import klayout.db as db
    import klayout.rdb as rdb

    top = cell or report.cell or "TOP"
    database = rdb.ReportDatabase("era-route check")
    database.generator = "era-route check"
    database.description = "era-route check: " + ("clean" if report.ok else "violations")
    database.original_file = source
    database.top_cell_name = top
    rcell = database.create_cell(top)
    cats = {}
    for kind in KINDS:
        cat = database.create_category(kind.replace("_", "-"))
        cat.description = CATEGORY_TEXT[kind]
        cats[kind] = cat
    for kind, text, boxes, nets in report.violations():
        item = database.create_item(rcell.rdb_id(), cats[kind].rdb_id())
        for b in boxes:
            item.add_value(db.DBox(*b))
        item.add_value(text)
        item.comment = ", ".join(nets)
    target = Path(path)
    with atomic_path(target) as tmp:
        database.save(str(tmp))
    return target
