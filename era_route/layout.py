"""Obstacles and pin shapes read from a GDS or OASIS layout with KLayout (`obstacles_from`).

`design.load_design` validates the JSON of ``obstacles_from`` and uses `LayoutFile` to read
the layout: one cell (named, or the only top cell), flattened through its whole hierarchy
(`Cell.begin_shapes_rec`, instance transformations applied), per layout layer
(layer, datatype). Shapes become KLayout Regions in database units; `polygons` merges them
and converts them to Shapely polygons (holes kept) in micrometres, dividing by the layout's
own database unit. Text labels are collected per layer for label pins. Nothing here changes
the file; every problem is a `DesignError` naming the JSON field.
"""

from __future__ import annotations

import difflib
import os

import klayout.db as db
import shapely
from shapely.geometry import Polygon
from shapely.validation import make_valid

from .errors import DesignError

__all__ = ["LayoutFile"]

_MAX_NAMES = 8  # cell / layer names listed in an error message


def _names(items: list[str]) -> str:
    shown = ", ".join(items[:_MAX_NAMES])
    return shown + (f", ... ({len(items)} in all)" if len(items) > _MAX_NAMES else "")


class LayoutFile:
    """One cell of a layout file, flattened; coordinates in the layout's database units.

    `file_where` / `cell_where` are the JSON paths errors about the file / cell name.
    `offset` (um) shifts every shape and label, rounded to the database unit.
    """

    def __init__(self, path: str, cell: str | None, file_where: str, cell_where: str,
                 offset: tuple[float, float] = (0.0, 0.0)) -> None:
        self.path = path
        self.label = os.path.basename(path)
        if not os.path.exists(path):
            raise DesignError(file_where, f"layout file not found: {path!r}")
        if os.path.isdir(path):
            raise DesignError(file_where, f"{path!r} is a directory, expected a GDS or OASIS file")
        self.layout = db.Layout()
        try:
            self.layout.read(path)
        except RuntimeError as exc:  # KLayout reports every reader problem this way
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            why = why if len(why) <= 160 else why[:157] + "..."
            raise DesignError(file_where, f"cannot read {path!r} as a layout: {why}") from None
        tops = sorted(c.name for c in self.layout.top_cells())
        if not tops:
            raise DesignError(file_where, f"{self.label!r} holds no cells")
        if cell is None:
            if len(tops) > 1:
                raise DesignError(cell_where, f"{self.label!r} has {len(tops)} top cells "
                                  f"({_names(tops)}); name the one to use with \"cell\"")
            cell = tops[0]
        found = self.layout.cell(cell)
        if found is None:
            every = sorted(c.name for c in self.layout.each_cell())
            close = difflib.get_close_matches(cell, every, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise DesignError(cell_where, f"no cell {cell!r} in {self.label!r}{hint}; its top "
                              f"cells: {_names(tops)}")
        self.cell = found
        self.dbu = self.layout.dbu
        upm = 1.0 / self.dbu  # database units per um: divide by it when it is an integer
        self._upm = round(upm) if abs(upm - round(upm)) < 1e-9 * upm else None
        self._shift = db.Vector(int(round(offset[0] / self.dbu)), int(round(offset[1] / self.dbu)))
        self._index: dict[int, tuple] = {}

    # ---------------------------------------------------------------------------- reading

    def _iter(self, pair: tuple[int, int], flags: int):
        li = self.layout.find_layer(pair[0], pair[1])
        if li is None:
            return None
        it = self.cell.begin_shapes_rec(li)
        it.shape_flags = flags
        return it

    def region(self, pair: tuple[int, int]) -> db.Region:
        """Every shape (boxes, polygons, paths) of layer `pair` in the cell and below it,
        transformed into the cell, not merged."""
        it = self._iter(pair, db.Shapes.SBoxes | db.Shapes.SPolygons | db.Shapes.SPaths)
        region = db.Region() if it is None else db.Region(it)
        return region.moved(self._shift) if self._shift != db.Vector() else region

    def texts(self, pair: tuple[int, int]) -> list[tuple[str, int, int]]:
        """(string, x, y) of every text label of layer `pair`, flattened, in dbu."""
        it = self._iter(pair, db.Shapes.STexts)
        out: list[tuple[str, int, int]] = []
        while it is not None and not it.at_end():
            text = it.shape().text.transformed(it.trans())
            p = text.trans.disp + self._shift
            out.append((text.string, p.x, p.y))
            it.next()
        return sorted(out)

    def layers_with_shapes(self) -> list[str]:
        """"L/D" of the layers that hold anything under the cell, sorted."""
        out = []
        for li in self.layout.layer_indexes():
            info = self.layout.get_info(li)
            if not self.cell.begin_shapes_rec(li).at_end():
                out.append((info.layer, info.datatype))
        return [f"{a}/{b}" for a, b in sorted(out)]

    def shapes_under(self, region: db.Region, x: int, y: int) -> list[db.Polygon]:
        """The (unmerged) polygons of `region` that hold the point, edges included; the
        first call on a region indexes its bounding boxes, so many labels cost little."""
        index = self._index.get(id(region))
        if index is None:
            polys = list(region.each())
            boxes = [p.bbox() for p in polys]
            tree = shapely.STRtree(shapely.box([b.left for b in boxes], [b.bottom for b in boxes],
                                               [b.right for b in boxes], [b.top for b in boxes]))
            index = self._index[id(region)] = (region, polys, tree)  # region kept: id stays valid
        _, polys, tree = index
        point = db.Point(x, y)
        hits = tree.query(shapely.points(x, y), predicate="intersects")
        return [polys[k] for k in sorted(hits.tolist()) if polys[k].inside(point)]

    @staticmethod
    def without(region: db.Region, boxes: list[db.Box]) -> db.Region:
        """`region` with the boxes cut out."""
        return region - db.Region(boxes)

    # ---------------------------------------------------------------------------- conversion

    def um(self, v: int) -> float:
        """A coordinate in um: exact division where the dbu is 1/n um (0.001 -> 12500/1000)."""
        return v / self._upm if self._upm is not None else v * self.dbu

    def box_um(self, b: db.Box) -> tuple[float, float, float, float]:
        return (self.um(b.left), self.um(b.bottom), self.um(b.right), self.um(b.top))

    def polygons(self, region: db.Region) -> list[Polygon]:
        """The merged region as Shapely polygons in um (holes kept), in a fixed order."""
        out: list[Polygon] = []
        for poly in region.merged().each():
            shell = [(self.um(p.x), self.um(p.y)) for p in poly.each_point_hull()]
            holes = [[(self.um(p.x), self.um(p.y)) for p in poly.each_point_hole(h)]
                     for h in range(poly.holes())]
            geom = Polygon(shell, holes)
            if geom.is_valid:
                out.append(geom)
                continue
            fixed = make_valid(geom)  # e.g. a hole touching the hull in a point
            # every polygon part, however deeply nested in collections (lines and points of
            # a repaired shape have no area and block nothing of their own)
            out.extend(g for g in _polygons(fixed) if g.area > 0)
        out.sort(key=lambda g: (g.bounds[1], g.bounds[0], g.bounds[3], g.bounds[2],
                                tuple(g.exterior.coords)))
        return out


def _polygons(geom) -> list[Polygon]:
    """The polygons in `geom`, taken out of (nested) collections and multipolygons."""
    if geom.geom_type == "Polygon":
        return [geom]
    return [p for part in getattr(geom, "geoms", ()) for p in _polygons(part)]
