"""Write designs/macro.gds, the layout `designs/macro.json` takes its obstacles from.

    python designs/make_macro.py [-o OUT.gds]

A hierarchical GDS (dbu 1 nm) with top cell TOP:

* BLOCK: an L-shaped polygon on 1/0, a polygon with two 45-degree edges on 2/0, and a
  3 x 1 array of the cell CONTACT (a 1 um square on 3/0); placed three times in TOP, as
  is, rotated by 90 degrees and mirrored + rotated by 270 degrees;
* an octagon on 3/0 (45-degree edges; mapped to every routing layer by macro.json);
* two 2 um pads on 1/0 with the text labels IN_A and OUT_A, which macro.json uses as pins.

The bytes are the same on every run: no timestamps, fixed cell and layer order.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import klayout.db as db

HERE = Path(__file__).resolve().parent
UM = 1000  # dbu per um


def _pts(coords):
    return [db.Point(round(x * UM), round(y * UM)) for x, y in coords]


def build() -> db.Layout:
    layout = db.Layout()
    layout.dbu = 1.0 / UM
    m1 = layout.layer(db.LayerInfo(1, 0))
    m2 = layout.layer(db.LayerInfo(2, 0))
    keep = layout.layer(db.LayerInfo(3, 0))
    top = layout.create_cell("TOP")
    block = layout.create_cell("BLOCK")
    contact = layout.create_cell("CONTACT")

    contact.shapes(keep).insert(db.Box(0, 0, 1 * UM, 1 * UM))
    block.shapes(m1).insert(db.Polygon(_pts([(0, 0), (14, 0), (14, 4), (4, 4), (4, 12), (0, 12)])))
    block.shapes(m2).insert(db.Polygon(_pts([(6, 6), (12, 6), (14, 8), (14, 14), (8, 14), (6, 12)])))
    # CONTACT at (1.5, 1.5), (1.5, 5.5), (1.5, 9.5): a 1 x 3 array, pitch 4 um
    block.insert(db.CellInstArray(contact.cell_index(), db.Trans(db.Vector(1500, 1500)),
                                  db.Vector(0, 4 * UM), db.Vector(UM, 0), 3, 1))

    for rot, mirror, x, y in ((0, False, 15, 12), (1, False, 62, 12),  # rot: multiples of 90 deg
                              (3, True, 30, 70)):
        top.insert(db.CellInstArray(block.cell_index(),
                                    db.Trans(rot, mirror, db.Vector(x * UM, y * UM))))

    c, r, a = (82.0, 45.0), 6.0, 2.5  # octagon: centre, half width, corner cut
    top.shapes(keep).insert(db.Polygon(_pts([
        (c[0] - r + a, c[1] - r), (c[0] + r - a, c[1] - r), (c[0] + r, c[1] - r + a),
        (c[0] + r, c[1] + r - a), (c[0] + r - a, c[1] + r), (c[0] - r + a, c[1] + r),
        (c[0] - r, c[1] + r - a), (c[0] - r, c[1] - r + a)])))

    for label, (x0, y0) in (("IN_A", (3, 17)), ("OUT_A", (95, 17))):
        top.shapes(m1).insert(db.Box(x0 * UM, y0 * UM, (x0 + 2) * UM, (y0 + 2) * UM))
        top.shapes(m1).insert(db.Text(label, db.Trans(db.Vector((x0 + 1) * UM, (y0 + 1) * UM))))
    return layout


def save_options() -> db.SaveLayoutOptions:
    opt = db.SaveLayoutOptions()
    opt.format = "GDS2"
    opt.gds2_write_timestamps = False  # BGNLIB/BGNSTR would carry the current time
    opt.gds2_write_cell_properties = False
    opt.gds2_write_file_properties = False
    opt.gds2_libname = "MACRO"
    return opt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", type=Path, default=HERE / "macro.gds")
    args = ap.parse_args()
    build().write(str(args.out), save_options())


if __name__ == "__main__":
    main()
