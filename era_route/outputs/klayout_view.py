"""KLayout viewing aids: a layer-properties file (`.lyp`) and a PNG of the whole die.

`lyp_text(design)` names and colours every GDS layer `outputs.gds` writes: per routing layer
its wires (hatched in the layer's colour), pins (solid, the same colour, thick frame) and
obstacles (grey cross-hatch); per via its cuts (dark solid, white frame); the die outline.
`klayout layout.gds -l layout.lyp` opens the layout with it. The XML is written by hand, in
a fixed order, so a rerun is byte-identical.

`png_bytes(result)` renders the routed layout offscreen with `klayout.lay.LayoutView` and
that layer file (for designs too big for a useful SVG).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import escape

from ..model import Design
from ..result import RoutingResult
from .atomic import atomic_write
from .gds import DIE_LAYER, OBSTACLE_DATATYPE_OFFSET, PIN_DATATYPE_OFFSET

__all__ = ["lyp_text", "write_lyp", "png_bytes", "write_png", "PNG_SIZE"]

# one colour per routing layer, bottom up (then repeated)
_PALETTE = ("#3b6fe0", "#e0413b", "#2fa84f", "#d39b1c", "#9b46c8", "#1fb3b3", "#e0609f", "#7d8c1e",
            "#5a5ae6", "#c8641e")
_OBSTACLE = "#808080"
_CUT_FILL, _CUT_FRAME = "#202020", "#ffffff"
_DIE = "#c0c0c0"
# KLayout's built-in stipples: I0 solid, I1 hollow, I5 light diagonal hatch, I9 cross-hatch
_WIRE_PATTERN, _PIN_PATTERN, _OBST_PATTERN, _CUT_PATTERN, _DIE_PATTERN = "I5", "I0", "I9", "I0", "I1"
PNG_SIZE = 1600  # pixels along the die's longer side


def _entry(name: str, source: tuple[int, int], fill: str, frame: str, pattern: str, width: int,
           transparent: bool = False) -> str:
    return (" <properties>\n"
            "  <expanded>false</expanded>\n"
            f"  <frame-color>{frame}</frame-color>\n"
            f"  <fill-color>{fill}</fill-color>\n"
            "  <frame-brightness>0</frame-brightness>\n"
            "  <fill-brightness>0</fill-brightness>\n"
            f"  <dither-pattern>{pattern}</dither-pattern>\n"
            "  <line-style/>\n"
            "  <valid>true</valid>\n"
            "  <visible>true</visible>\n"
            f"  <transparent>{'true' if transparent else 'false'}</transparent>\n"
            f"  <width>{width}</width>\n"
            "  <marked>false</marked>\n"
            "  <xfill>false</xfill>\n"
            "  <animation>0</animation>\n"
            f"  <name>{escape(name)}</name>\n"
            f"  <source>{source[0]}/{source[1]}@1</source>\n"
            " </properties>\n")


def lyp_text(design: Design) -> str:
    """The layer-properties XML for the GDS `outputs.gds.write_gds` writes of `design`."""
    parts = ['<?xml version="1.0" encoding="utf-8"?>\n', "<layer-properties>\n"]
    for i, layer in enumerate(design.layers):
        L, D = layer.gds
        colour = _PALETTE[i % len(_PALETTE)]
        parts.append(_entry(f"{layer.name} wires", (L, D), colour, colour, _WIRE_PATTERN, 1))
        parts.append(_entry(f"{layer.name} pins", (L, D + PIN_DATATYPE_OFFSET), colour, colour, _PIN_PATTERN, 2))
        parts.append(_entry(f"{layer.name} obstacles", (L, D + OBSTACLE_DATATYPE_OFFSET), _OBSTACLE, _OBSTACLE,
                            _OBST_PATTERN, 1, transparent=True))
    for via in design.vias:
        parts.append(_entry(f"{via.name} cuts ({via.lower}-{via.upper})", tuple(via.gds), _CUT_FILL, _CUT_FRAME,
                            _CUT_PATTERN, 1))
    parts.append(_entry("die", DIE_LAYER, _DIE, _DIE, _DIE_PATTERN, 1))
    parts.append(" <name/>\n</layer-properties>\n")
    return "".join(parts)


def write_lyp(design: Design, path: str | os.PathLike[str]) -> Path:
    """Write `lyp_text(design)` atomically to `path`; returns the path."""
    return atomic_write(path, lyp_text(design))


def png_bytes(result: RoutingResult, size: int = PNG_SIZE) -> bytes:
    """A PNG of the whole die (`size` pixels along its longer side), drawn by KLayout."""
    import klayout.db as db
    import klayout.lay as lay

    from .gds import build_layout

    x0, y0, x1, y1 = result.design.die
    w, h = max(x1 - x0, 1e-9), max(y1 - y0, 1e-9)
    scale = size / max(w, h)
    px, py = max(int(round(w * scale)), 16), max(int(round(h * scale)), 16)
    view = lay.LayoutView()
    view.show_layout(build_layout(result), False)
    with tempfile.TemporaryDirectory(prefix="era-route-lyp-") as tmp:
        props = Path(tmp) / "layers.lyp"
        props.write_text(lyp_text(result.design), encoding="utf-8")
        view.load_layer_props(str(props))
    view.set_config("background-color", "#ffffff")
    view.set_config("grid-visible", "false")
    view.set_config("text-visible", "false")
    view.max_hier()
    margin = 0.02 * max(w, h)
    view.zoom_box(db.DBox(x0 - margin, y0 - margin, x1 + margin, y1 + margin))
    return bytes(view.get_pixels_with_options(px, py, 0, 1, 0.0, db.DBox()).to_png_data())


def write_png(result: RoutingResult, path: str | os.PathLike[str], size: int = PNG_SIZE) -> Path:
    """Write `png_bytes(result, size)` atomically to `path`; returns the path."""
    return atomic_write(path, png_bytes(result, size))
