"""era-route: a maze router for VLSI and PCB layout on an 8-connected grid, built on ERA*.

    import era_route as er
    design = er.load_design("designs/tiny.json")
    result = er.route(design)                 # ERA* by default; algorithm="astar" | "ra"
    er.write_all(result, "tiny_routed")       # GDS, DEF + LEF, report JSON, SVG
    path = er.find_path(blocked, (0, 0), (9, 9))   # the search core on its own
"""

from .design import load_design
from .errors import DesignError, EraRouteError, SearchError
from .model import Design
from .outputs import write_all, write_def, write_gds, write_lef, write_report, write_svg
from .result import NetResult, RoutingResult, Via, Wire
from .router import route
from .search import Path, Searcher, find_path, path_metrics, warmup

__version__ = "0.1.0"

__all__ = [
    "Design", "DesignError", "EraRouteError", "NetResult", "Path", "RoutingResult", "SearchError",
    "Searcher", "Via", "Wire", "find_path", "load_design", "path_metrics", "route", "warmup",
    "write_all", "write_def", "write_gds", "write_lef", "write_report", "write_svg",
]
