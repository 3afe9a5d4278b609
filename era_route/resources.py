"""Resource limits: refuse a grid that would not fit in memory before allocating any of it.

The router holds a few arrays over every grid node (blocked flags, forbidden-move masks,
pin-ownership, the search's marks and records). `BYTES_PER_NODE` bounds their sum, and
`FIXED_BYTES` the temporaries that do not grow with the grid (rasterising a large obstacle
goes tile by tile); a test measures the real peak allocation against both. The default
limit is what fits in `MEMORY_FRACTION` of the memory available when routing starts.
"""

from __future__ import annotations

import os

from .errors import EraRouteError
from .grid import GridGeometry
from .model import Design

__all__ = ["BYTES_PER_NODE", "FIXED_BYTES", "MEMORY_FRACTION", "ResourceLimitError", "available_memory",
           "default_max_nodes", "grid_nodes", "check_grid_size"]

BYTES_PER_NODE = 48  # upper bound of the router's per-node arrays (measured: 33-38; tests/test_trust.py)
FIXED_BYTES = 64 << 20  # temporaries independent of the grid size (rasterising tile by tile)
MEMORY_FRACTION = 0.8


class ResourceLimitError(EraRouteError):
    """The design needs more memory (grid nodes) than the limit allows."""


def available_memory() -> int:
    """Bytes of memory available to a new allocation (Linux MemAvailable, else physical)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_AVPHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return 4 << 30  # unknown platform: assume 4 GiB


def default_max_nodes() -> int:
    """Grid nodes that fit in `MEMORY_FRACTION` of the available memory."""
    return max(int(available_memory() * MEMORY_FRACTION) - FIXED_BYTES, 0) // BYTES_PER_NODE


def grid_nodes(design: Design) -> tuple[int, int, int]:
    """(layers, rows, cols) of the design's routing grid, computed without allocating it."""
    return GridGeometry.of(design).shape


def check_grid_size(design: Design, max_nodes: int | None = None) -> int:
    """Raise `ResourceLimitError` when the grid has more nodes than `max_nodes`.

    `max_nodes=None` takes `default_max_nodes()`. Returns the node count.
    """
    L, R, C = grid_nodes(design)
    nodes = L * R * C
    auto = max_nodes is None
    limit = default_max_nodes() if auto else int(max_nodes)
    if nodes > limit:
        need = nodes * BYTES_PER_NODE + FIXED_BYTES
        where = (f"{MEMORY_FRACTION:.0%} of the {_gb(available_memory())} of memory available"
                 if auto else "--max-nodes / max_nodes")
        raise ResourceLimitError(
            f"grid.pitch: the grid has {L} x {R} x {C} = {nodes:,} nodes and needs about "
            f"{_gb(need)} ({BYTES_PER_NODE} bytes per node and {_gb(FIXED_BYTES)}), above the limit of {limit:,} nodes "
            f"({where}); use a coarser grid.pitch, or raise the limit with --max-nodes")
    return nodes


def _gb(n: float) -> str:
    return f"{n / 1e9:.2f} GB" if n >= 1e8 else f"{n / 1e6:.1f} MB"
