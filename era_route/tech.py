"""The technology every stage reads: per-layer wire rules and per-pair vias, resolved.

`Tech.of(design)` turns the design model's layers and vias (where a layer may leave its
width or spacing to `Rules`, and a via may be the `size` square shorthand) into one frozen
description with every value filled in. The rasteriser, the stencils, pin reservations and
stubs, the router, the checker and the writers look rules up here, and nowhere else:

* `Tech.layers[l]`: width, spacing (and spacing table), allowed moves of layer l;
* `Tech.via(j)`: the via joining layers j and j+1 (one way to find a pair's via), with its
  bottom-metal, cut and top-metal rectangles;
* the clearance formulas (the one place each is written down):
  - a wire centreline on layer l against foreign copper or an obstacle of width W:
    ``clear_centre(l, W) = spacing(l, W) + w_l / 2``;
  - two wire centrelines on layer l: ``centre_to_centre(l) = w_l + spacing(l)``;
  - a copper rectangle (via metal, pin) against foreign copper of width W:
    ``spacing(l, W)``.

Spacing between two shapes follows the wider one (LEF SPACINGTABLE rows are by width);
`spacing(l, W)` is the rule for a shape of width W against the layer's own wires and
vias, so the router's routed copper uses `routed_spacing(l)`, the rule among the widest
copper it draws on the layer (wire or via metal).
"""

from __future__ import annotations

from dataclasses import dataclass

from .model import Design, EndOfLine, Rect, SpacingTable, ViaDef


@dataclass(frozen=True)
class LayerTech:
    """One routing layer with its rules resolved."""

    index: int
    name: str
    gds: tuple[int, int]
    width: float
    spacing: float  # for shapes no wider than the widest routed copper on the layer
    directions: str
    direction: str | None
    table: SpacingTable | None
    min_area: float | None = None  # checked; the router grows short pieces (era_route.minarea)
    end_of_line: EndOfLine | None = None  # checked, not yet honoured by the router
    wrong_way_cost: int | None = None  # a move across `direction` costs this many times its length

    @property
    def half(self) -> float:
        return self.width / 2.0

    def spacing_for(self, width: float) -> float:
        """The spacing a shape of `width` needs from the layer's routed copper (at least
        the layer's own spacing; more for wide shapes where a spacing table says so)."""
        if self.table is None:
            return self.spacing
        return max(self.spacing, self.table.spacing(width))


@dataclass(frozen=True)
class ViaTech:
    """The via joining layers `lower` and `lower + 1`."""

    pair: int  # = lower
    name: str
    gds: tuple[int, int]  # the cut layer
    bottom: Rect  # metal on layer `pair`, relative to the via centre
    cut: Rect
    top: Rect  # metal on layer `pair + 1`
    cut_spacing: float
    definition: ViaDef
    alt: int = 0  # 0: the pair's via; k > 0: its alternate shape k - 1 (`ViaDef.alternates`)
    alternates: tuple["ViaTech", ...] = ()  # on the pair's via (alt 0): its alternates, alt 1, 2, ...

    @property
    def lower(self) -> int:
        return self.pair

    @property
    def upper(self) -> int:
        return self.pair + 1

    def metal(self, layer: int) -> Rect:
        """The via's metal rectangle on `layer` (its lower or upper layer)."""
        if layer == self.pair:
            return self.bottom
        if layer == self.pair + 1:
            return self.top
        raise ValueError(f"via {self.name} has no metal on layer {layer}")


def centre_clearance(width: float, spacing: float) -> float:
    """How far a wire centreline of `width` stays from foreign copper it must be `spacing`
    from: the one place this formula is written."""
    return spacing + width / 2.0


def centre_to_centre(width: float, spacing: float) -> float:
    """How far apart two wire centrelines of `width` stay to be `spacing` apart."""
    return width + spacing


def rect_width(r: Rect) -> float:
    """Width of a rectangle in the sense of the spacing rules: its shorter side."""
    return min(r[2] - r[0], r[3] - r[1])


def shifted(r: Rect, x: float, y: float) -> Rect:
    return (r[0] + x, r[1] + y, r[2] + x, r[3] + y)


@dataclass(frozen=True)
class Tech:
    layers: tuple[LayerTech, ...]
    vias: tuple[ViaTech | None, ...]  # per adjacent pair (j, j+1); None: no via there
    via_cost: float

    @classmethod
    def of(cls, design: Design) -> "Tech":
        """The design's technology. Cached on the (frozen) design object."""
        got = design.__dict__.get("_tech")
        if got is None:
            got = _build(design)
            object.__setattr__(design, "_tech", got)
        return got

    # lookups ---------------------------------------------------------------------------
    def via(self, pair: int, alt: int = 0) -> ViaTech | None:
        """The via between layers `pair` and `pair + 1` (None where there is none), or its
        alternate shape `alt` (1, 2, ...; see `ViaDef.alternates`)."""
        v = self.vias[pair] if 0 <= pair < len(self.vias) else None
        return v if v is None or alt == 0 else v.alternates[alt - 1]

    def shapes(self, pair: int) -> tuple[ViaTech, ...]:
        """The pair's via and then its alternates, in the order to try them; () if none."""
        v = self.via(pair)
        return () if v is None else (v, *v.alternates)

    def vias_on(self, layer: int) -> list[tuple[int, ViaTech]]:
        """(pair, via) of each via with metal on `layer`: the pair below, then above."""
        return [(j, v) for j in (layer - 1, layer) if (v := self.via(j)) is not None]

    def width(self, layer: int) -> float:
        return self.layers[layer].width

    def spacing(self, layer: int, width: float = 0.0) -> float:
        """Spacing on `layer` between routed copper and a shape of `width`."""
        return self.layers[layer].spacing_for(width)

    # clearance formulas ----------------------------------------------------------------
    def clear_centre(self, layer: int, width: float = 0.0) -> float:
        """How far a wire centreline on `layer` stays from foreign copper of `width`."""
        return centre_clearance(self.layers[layer].width, self.spacing(layer, width))

    def centre_to_centre(self, layer: int) -> float:
        """How far apart two wire centrelines of different nets on `layer` stay."""
        ly = self.layers[layer]
        return centre_to_centre(ly.width, ly.spacing)


def _pair_vias(design: Design) -> list[ViaDef | None]:
    """The ViaDef joining layers i and i+1 for each i: matched by layer names, falling back
    to design.vias[i]; None where the design has none."""
    names = [layer.name for layer in design.layers]
    out: list[ViaDef | None] = []
    for i in range(len(names) - 1):
        found = next((v for v in design.vias if {v.lower, v.upper} == {names[i], names[i + 1]}), None)
        if found is None and i < len(design.vias):
            found = design.vias[i]
        out.append(found)
    return out


def _build(design: Design) -> Tech:
    r = design.rules
    pairs = _pair_vias(design)
    vias: list[ViaTech | None] = []
    for j, v in enumerate(pairs):
        if v is None:
            vias.append(None)
            continue
        flip = v.lower == design.layers[j + 1].name  # written upside down: metal follows the layers
        alts = []
        for k, a in enumerate(v.alternates):
            ab, at = (a.top, a.bottom) if flip else (a.bottom, a.top)
            alts.append(ViaTech(j, a.name, tuple(v.gds), ab, a.cut, at, float(v.cut_spacing), v, k + 1))
        bottom, cut, top = v.rects()
        if flip:
            bottom, top = top, bottom
        vias.append(ViaTech(j, v.name, tuple(v.gds), bottom, cut, top, float(v.cut_spacing), v, 0, tuple(alts)))
    layers = []
    for i, ly in enumerate(design.layers):
        w = float(r.wire_width if ly.width is None else ly.width)
        s = float(r.spacing if ly.spacing is None else ly.spacing)
        if ly.spacing_table is not None:
            widest = w
            for j in (i - 1, i):
                if 0 <= j < len(vias) and vias[j] is not None:
                    widest = max(widest, rect_width(vias[j].metal(i)))
            s = max(s, ly.spacing_table.spacing(widest))
        layers.append(LayerTech(i, ly.name, tuple(ly.gds), w, s, ly.directions, ly.direction,
                                ly.spacing_table, ly.min_area, ly.end_of_line, ly.wrong_way_cost))
    return Tech(tuple(layers), tuple(vias), float(r.via_cost))


