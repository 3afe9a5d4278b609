"""RoutingResult: what the router produced, in micrometres, for the writers and the user.

The writers (GDS, DEF/LEF, report, picture) read only these classes and the `Design`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .model import Design


@dataclass(frozen=True)
class Wire:
    """A polyline of width `Design.rules.wire_width` through node centres on one layer.

    Consecutive points differ by a horizontal, vertical or 45-degree step, except a pin stub
    (`stub=True`), which is the straight segment from an off-grid point pin to its node.
    Collinear interior points are merged away.
    """

    layer: str
    points: tuple[tuple[float, float], ...]
    stub: bool = False

    @property
    def length(self) -> float:
        return sum(
            math.hypot(x1 - x0, y1 - y0)
            for (x0, y0), (x1, y1) in zip(self.points, self.points[1:])
        )


@dataclass(frozen=True)
class Via:
    """A via of `Design.vias[index]` centred at (x, y), joining layers index and index + 1."""

    index: int
    x: float
    y: float


@dataclass
class NetResult:
    name: str
    status: str  # "routed" or "failed"
    pins: int
    wires: list[Wire] = field(default_factory=list)
    vias: list[Via] = field(default_factory=list)
    reason: str | None = None  # why it failed
    length: float = 0.0  # um, sum of wire lengths (stubs included)
    bends45: int = 0
    bends90: int = 0
    lower_bound: float = 0.0  # um, octile minimum spanning tree of the pin nodes
    expanded: int = 0  # nodes expanded by the kernel for this net
    time_s: float = 0.0

    @property
    def ratio(self) -> float | None:
        """Routed length over the lower bound (None when the bound is 0 or the net failed)."""
        if self.status != "routed" or self.lower_bound <= 0.0:
            return None
        return self.length / self.lower_bound


@dataclass
class RoutingResult:
    design: Design
    nets: list[NetResult]  # in routing order
    algorithm: str
    order: str
    timings: dict[str, float] = field(default_factory=dict)  # load, rasterise, route, write (s)

    @property
    def failed(self) -> list[NetResult]:
        return [n for n in self.nets if n.status != "routed"]

    @property
    def total_length(self) -> float:
        return sum(n.length for n in self.nets)

    @property
    def total_vias(self) -> int:
        return sum(len(n.vias) for n in self.nets)
