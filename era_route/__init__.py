"""era-route: a maze router for VLSI and PCB layout on an 8-connected grid, built on ERA*.

    import era_route as er
    design = er.load_design("designs/tiny.json")
    result = er.route(design)                 # ERA* by default; algorithm="astar" | "ra"
    er.write_all(result, "tiny_routed")       # GDS, DEF + LEF, report JSON, SVG
    path = er.find_path(blocked, (0, 0), (9, 9))   # the search core on its own
"""

from .check import CheckReport, check_def, check_gds
from .design import load_design
from .lefdef import ImportedDesign, load_def
from .errors import DesignError, EraRouteError, SearchError
from .model import Design
from .outputs import (FORMATS, print_summary, report_dict, write_all, write_def, write_gds, write_lef,
                      write_report, write_svg, write_timings)
from .resources import ResourceLimitError, check_grid_size, default_max_nodes
from .result import NetResult, RoutingResult, Via, Wire
from .router import ORDERS, route
from .search import ALGORITHMS, Path, Searcher, find_path, path_metrics, warmup

__version__ = "0.1.0"

__all__ = [
    "ALGORITHMS", "CheckReport", "Design", "DesignError", "EraRouteError", "FORMATS", "NetResult", "ORDERS",
    "Path", "ResourceLimitError", "RoutingResult", "SearchError", "Searcher", "Via", "Wire", "check_def", "check_gds", "check_grid_size", "default_max_nodes", "find_path",
    "ImportedDesign", "load_def", "load_design", "path_metrics", "print_summary", "report_dict", "route", "warmup", "write_all",
    "write_def", "write_gds", "write_lef", "write_report", "write_svg", "write_timings",
]
