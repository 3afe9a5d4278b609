"""RoutingResult: what the router produced, in micrometres, for the writers and the user.

The writers (GDS, DEF/LEF, report, picture) read only these classes and the `Design`
(its rules resolved per layer and per via by `era_route.tech.Tech.of(design)`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .model import Design


@dataclass(frozen=True)
class Wire:
    """A polyline through node centres on one layer, of that layer's wire width
    (`Tech.of(design).width(l)`: the layer's own `width`, else `Design.rules.wire_width`).

    Consecutive points differ by a horizontal, vertical or 45-degree step of whole pitches,
    except in a pin stub (`stub=True`), which runs from an off-grid point pin to its node in
    one or two pieces that are themselves horizontal, vertical or at 45 degrees (in whole
    nanometres), or in an area patch (also `stub=True`), a straight piece from a pin-access
    via's centre on its lower layer that brings the pin's copper there up to the layer's
    minimum area (`PinSite.patch`). Collinear interior points are merged away.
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
    """A via centred at (x, y) joining layers `index` and `index + 1`: the via
    `Tech.of(design).via(index)`, whose bottom metal, cut and top metal rectangles are
    relative to (x, y) (for a loaded design, the same via as `Design.vias[index]`)."""

    index: int
    x: float
    y: float
    alt: int = 0  # the via's shape: 0 the pair's via, k its alternate k (`Tech.via(index, alt)`)


@dataclass
class NetResult:
    name: str
    status: str  # "routed" or "failed"
    pins: int
    wires: list[Wire] = field(default_factory=list)
    vias: list[Via] = field(default_factory=list)
    reason: str | None = None  # why it failed
    blocked_by: list[str] = field(default_factory=list)  # failed: routed nets whose wires are in the way
    ripped: int = 0  # times rip-up removed this net's wires to make room for another net
    length: float = 0.0  # um, sum of wire lengths (stubs included)
    bends45: int = 0
    bends90: int = 0
    lower_bound: float = 0.0  # um, octile minimum spanning tree of the pin nodes
    expanded: int = 0  # nodes expanded by the kernel for this net
    time_s: float = 0.0
    # routed: the rule problems the router knows it left (merged-width spacing, a piece
    # below minimum area that no stub could grow); 0 for copper it built clean
    problems: int = 0

    @property
    def ratio(self) -> float | None:
        """Routed length over the lower bound (None when the bound is 0 or the net failed)."""
        if self.status != "routed" or self.lower_bound <= 0.0:
            return None
        return self.length / self.lower_bound


@dataclass
class RipupSummary:
    """What rip-up and reroute did (all deterministic, except when `stopped` is "time")."""

    enabled: bool = False
    passes: int = 0  # passes over the failed nets that ran
    attempts: int = 0  # rip-ups tried (a failed net, and the routed nets in its way)
    accepted: int = 0  # attempts kept: they routed more nets than they ripped up
    ripped: dict[str, int] = field(default_factory=dict)  # net -> times ripped up (by name)
    expanded: int = 0  # nodes expanded by diagnosis and attempts, beyond the kept routes
    stopped: str = "off"  # "off" (rip-up disabled), "done" (nothing left to try), "passes",
    #                        "budget" or "time" (that limit was reached)
    budget: int = 0  # the nodes rip-up could expand (effort x the first pass's; 0 = no limit)
    work: int = 0  # the nodes rip-up expanded (diagnosis, checks and attempts)
    net_effort: float | None = None  # each failed net's trials: at most this many times the
    #                                  work of the nets involved (None = no per-net limit)
    work_by_net: dict[str, int] = field(default_factory=dict)  # failed net -> nodes its trials expanded
    capped: int = 0  # failed nets whose trials stopped at their own limit (or the budget's rest)


@dataclass
class RepairSummary:
    """What rule repair did (`era_route.repair`; deterministic)."""

    enabled: bool = False
    passes: int = 0  # passes over the nets with rule problems that ran
    nets: int = 0  # routed nets with rule problems when it began
    attempts: int = 0  # reroutes tried (a net with problems, and the routed nets around them)
    accepted: int = 0  # attempts kept: every net involved routed, with fewer problems in all
    problems_before: int = 0  # rule problems the router knew of when it began
    problems_after: int = 0  # ... and when it ended
    budget: int = 0  # the nodes it could expand (effort x the first pass's; 0 = no limit)
    work: int = 0  # the nodes it expanded
    stopped: str = "off"  # "off", "done" (no pass left to run, or one kept nothing) or "budget"
    # then, with or without repair, the via shapes (`era_route.viashape`): grid vias given
    # another shape of their via, and the rule problems before and after
    vias_reshaped: int = 0
    problems_routed: int = 0
    problems_final: int = 0


@dataclass
class RoutingResult:
    design: Design
    nets: list[NetResult]  # in routing order
    algorithm: str
    order: str
    timings: dict[str, float] = field(default_factory=dict)  # load, rasterise, route, write (s)
    seed: int | None = None  # the seed of order "random"
    cleanup: bool = True  # whether the clean-up pass shortened the paths (route()'s default)
    ripup: RipupSummary = field(default_factory=RipupSummary)
    repair: RepairSummary = field(default_factory=RepairSummary)
    guides: dict | None = None  # the global route's guides (net -> [(layer, x1, y1, x2, y2)], DEF units)
    # with guides: (connections found in their corridor, connections searched beyond it)
    corridor_searches: tuple[int, int] | None = None
    # nodes expanded by each net's first-pass route (as `nets`), before rip-up rerouted any
    first_pass_expanded: list[int] | None = None
    # the route phase's parts (s): "first pass", "rip-up", "repair", "diagnosis" (the
    # final reasons of the nets still failing); wall-clock, like `timings`
    route_phases: dict[str, float] = field(default_factory=dict)
    # (connections the free-space labels proved to have no way, labellings made: era_route.components)
    proved_apart: tuple[int, int] = (0, 0)

    @property
    def failed(self) -> list[NetResult]:
        return [n for n in self.nets if n.status != "routed"]

    @property
    def total_length(self) -> float:
        return sum(n.length for n in self.nets)

    @property
    def total_vias(self) -> int:
        return sum(len(n.vias) for n in self.nets)
