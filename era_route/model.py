"""The design model: what a user hands the router, validated and in micrometres.

Every length in these classes is in micrometres, whatever the design file's `units`;
`design.load_design` converts. Objects are frozen so nothing downstream can change
what the user gave.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

from shapely.geometry import Polygon


#: Values of `Layer.directions`: which planar moves wires may take on the layer.
#: "all": the eight (0, 45, 90, 135 degrees ...); "manhattan": horizontal and vertical;
#: "horizontal" / "vertical": that preferred direction only (LEF DIRECTION with no
#: wrong-way wiring). Vias are allowed on every layer whatever its directions.
LAYER_DIRECTIONS = ("all", "manhattan", "horizontal", "vertical")
#: Values of `Layer.direction`: the preferred wiring direction (LEF DIRECTION), or None.
PREFERRED_DIRECTIONS = ("horizontal", "vertical")

Rect = tuple[float, float, float, float]  # x0 y0 x1 y1, x0 < x1, y0 < y1


@dataclass(frozen=True)
class SpacingTable:
    """LEF ``SPACINGTABLE PARALLELRUNLENGTH``: the spacing two shapes on a layer need, by
    the width of the wider one (row i applies from ``widths[i]`` on) and the length they run
    side by side (column j from ``lengths[j]`` on). ``widths[0]`` and ``lengths[0]`` are 0."""

    lengths: tuple[float, ...]
    widths: tuple[float, ...]
    spacings: tuple[tuple[float, ...], ...]  # [width row][length column]

    def spacing(self, width: float, run: float = math.inf) -> float:
        """Spacing for a wider-shape `width` over a parallel run `run` (default: the longest
        column, the value that holds whatever the run)."""
        i = max(bisect.bisect_right(self.widths, width + 1e-9) - 1, 0)
        j = max(bisect.bisect_right(self.lengths, run + 1e-9) - 1, 0)
        return self.spacings[i][j]


@dataclass(frozen=True)
class EndOfLine:
    """LEF ``SPACING spacing ENDOFLINE width WITHIN within``: an edge of copper shorter than
    `width` (a line end) needs `spacing` to foreign copper in front of it, over the edge
    widened by `within` on both sides."""

    spacing: float
    width: float
    within: float


@dataclass(frozen=True)
class Layer:
    """A routing layer, bottom to top in `Design.layers`.

    `width` and `spacing` are the layer's own rules (None: `Rules.wire_width` /
    `Rules.spacing`); `era_route.tech` resolves them, and every stage reads them there."""

    name: str
    gds: tuple[int, int]  # (layer, datatype) of its wires in GDS
    directions: str = "all"  # one of LAYER_DIRECTIONS: the planar moves wires may take
    width: float | None = None  # wire width
    spacing: float | None = None  # minimum spacing of wires (narrow shapes) on the layer
    direction: str | None = None  # preferred direction (PREFERRED_DIRECTIONS), informative
    spacing_table: SpacingTable | None = None  # width-dependent spacing, if the design gives one
    min_area: float | None = None  # LEF AREA (um^2): every piece of merged copper at least this
    end_of_line: EndOfLine | None = None  # LEF SPACING ... ENDOFLINE ... WITHIN ...
    # with a preferred `direction`: a move across it costs this many times its length (the
    # router then searches with weighted A*); None: every allowed move costs its length
    wrong_way_cost: int | None = None


@dataclass(frozen=True)
class ViaDef:
    """The via between `lower` and `upper` (adjacent layers).

    Its metal is the rectangle `bottom` on `lower` and `top` on `upper`, and its cut is
    `cut` on the via's own GDS layer, each relative to the via centre (not necessarily
    square or centred). None stands for the square of side `size` centred on the via, the
    shorthand of design files that give only `size`."""

    name: str
    gds: tuple[int, int]
    size: float
    lower: str
    upper: str
    bottom: Rect | None = None
    cut: Rect | None = None
    top: Rect | None = None
    cut_spacing: float = 0.0  # minimum distance between cuts of this via layer
    # other shapes of a via between the same layers, through the same cut layer (a LEF's
    # other fixed vias): the router may use them for pin access, where the main one's metal
    # does not fit
    alternates: tuple["ViaShape", ...] = ()

    def rects(self) -> tuple[Rect, Rect, Rect]:
        """(bottom, cut, top) rectangles relative to the via centre."""
        a = self.size / 2.0
        sq = (-a, -a, a, a)
        return (self.bottom or sq, self.cut or sq, self.top or sq)


@dataclass(frozen=True)
class ViaShape:
    """An alternate shape of a `ViaDef`: its own name and rectangles (relative to the via
    centre), the same layers, cut layer and cut spacing."""

    name: str
    bottom: Rect
    cut: Rect
    top: Rect


@dataclass(frozen=True)
class Obstacle:
    """A keep-out polygon; `layer=None` blocks every layer."""

    polygon: Polygon
    layer: str | None
    path: str  # JSON path of its entry, e.g. "obstacles[3]"


@dataclass(frozen=True)
class Pin:
    """A net terminal: a point (`at`) or a rectangle (`rect`), on one layer."""

    layer: str
    at: tuple[float, float] | None = None
    rect: tuple[float, float, float, float] | None = None  # x0 y0 x1 y1, x0<x1, y0<y1
    path: str = ""  # e.g. "nets[3].pins[1]"
    # all copper of a pin with several shapes (LEF ports): (layer, (x0, y0, x1, y1)), the
    # main `layer`/`rect` among them; a wire may join the pin at any of them. () otherwise.
    shapes: tuple[tuple[str, tuple[float, float, float, float]], ...] = ()

    @property
    def centre(self) -> tuple[float, float]:
        if self.at is not None:
            return self.at
        x0, y0, x1, y1 = self.rect  # type: ignore[misc]
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0)


@dataclass(frozen=True)
class Net:
    name: str
    pins: tuple[Pin, ...]
    path: str = ""  # e.g. "nets[3]"


@dataclass(frozen=True)
class Rules:
    wire_width: float
    spacing: float
    via_cost: float


@dataclass(frozen=True)
class GridSpec:
    """Routing nodes sit at origin + (i, j) * pitch inside the die."""

    pitch: float
    origin: tuple[float, float]


@dataclass(frozen=True)
class Design:
    name: str
    units: str  # as written in the file: "um" or "nm" (the model itself is always in um)
    die: tuple[float, float, float, float]
    grid: GridSpec
    rules: Rules
    layers: tuple[Layer, ...]
    vias: tuple[ViaDef, ...]
    obstacles: tuple[Obstacle, ...]
    nets: tuple[Net, ...]
    source: str | None = field(default=None, compare=False)  # file it came from, if any

    def layer_index(self, name: str) -> int:
        for i, layer in enumerate(self.layers):
            if layer.name == name:
                return i
        raise KeyError(name)
