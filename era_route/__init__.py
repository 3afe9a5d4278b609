"""era-route: a maze router for VLSI and PCB layout on an 8-connected grid, built on ERA*.

    import era_route as er
    design = er.load_design("designs/tiny.json")
    result = er.route(design)                 # ERA* by default; algorithm="astar" | "ra"
    er.write_all(result, "tiny_routed")       # GDS, DEF + LEF, report JSON, SVG
    path = er.find_path(blocked, (0, 0), (9, 9))   # the search core on its own

The names below are loaded on first use: `import era_route` itself is cheap, so the command
line starts quickly and a Ctrl-C while numba, shapely and KLayout load is the CLI's to
handle (it exits 130 in one line).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name -> the module (of this package) that defines it
_EXPORTS = {
    "CheckReport": "check", "check_def": "check", "check_gds": "check",
    "load_design": "design",
    "ImportedDesign": "lefdef", "load_def": "lefdef",
    "CheckError": "errors", "DesignError": "errors", "EraRouteError": "errors", "SearchError": "errors",
    "Design": "model",
    "DEFAULT_FORMATS": "outputs", "FORMATS": "outputs", "print_summary": "outputs", "report_dict": "outputs", "write_all": "outputs",
    "write_def": "outputs", "write_gds": "outputs", "write_lef": "outputs", "write_report": "outputs",
    "write_svg": "outputs", "write_timings": "outputs",
    "ResourceLimitError": "resources", "check_grid_size": "resources", "default_max_nodes": "resources",
    "NetResult": "result", "RoutingResult": "result", "Via": "result", "Wire": "result",
    "ORDERS": "router", "route": "router",
    "ALGORITHMS": "search", "Path": "search", "Searcher": "search", "find_path": "search",
    "path_metrics": "search", "warmup": "search", "MoveCosts": "search", "WEIGHTED_ALGORITHMS": "search",
    "route_batch": "batch",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'era_route' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, imported eagerly
    from .batch import route_batch
    from .check import CheckReport, check_def, check_gds
    from .design import load_design
    from .errors import CheckError, DesignError, EraRouteError, SearchError
    from .lefdef import ImportedDesign, load_def
    from .model import Design
    from .outputs import (DEFAULT_FORMATS, FORMATS, print_summary, report_dict, write_all, write_def, write_gds, write_lef,
                          write_report, write_svg, write_timings)
    from .resources import ResourceLimitError, check_grid_size, default_max_nodes
    from .result import NetResult, RoutingResult, Via, Wire
    from .router import ORDERS, route
    from .search import ALGORITHMS, WEIGHTED_ALGORITHMS, MoveCosts, Path, Searcher, find_path, path_metrics, warmup
