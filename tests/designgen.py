"""Random valid era-route designs (format v1 dicts), for Hypothesis tests and benchmarks.

One generator, two sources of randomness:

    from designgen import designs, random_design
    @given(designs())                         # a Hypothesis strategy (shrinks well)
    def test_x(d): ...
    d = random_design(seed=7, size=(40, 60))  # plain `random.Random`, for benchmarks

What is generated (all in um, pitch 1, default grid origin, so nodes at k + 0.5):

* a die of `size` x `size` (each side drawn separately) at the origin;
* 1-2 layers (`layers`), rules w = s = 0.4 or w = 0.3, s = 0.5; with two layers the vias
  are either omitted (defaults) or given explicitly; with `per_layer`, each layer may also
  have its own width and spacing (`LAYER_RULES`) and an explicit via may be given by
  rectangular, off-centre bottom / cut / top metal; with `eol`, layers may carry an
  end-of-line rule wide enough that wire ends and via pads are line ends;
* 0..`max_obstacles` axis-aligned rect obstacles (some on one layer only, some possibly
  sticking out of the die);
* 2..`max_nets` nets of 2..4 pins: point pins (on a node, or off the grid on a 0.05 um
  raster) and small rect pads, each on a random layer. Every pin keeps `obstacle_clearance`
  from the obstacles on its layer and sits wholly `margin` inside the die; pins of
  different nets are at least `net_separation` apart (on any layer). A net whose pins do
  not fit after a few tries is dropped (so a crowded draw may have fewer nets).

Nothing promises that every net is routable: a pin can be boxed in by obstacles or by
other nets, and the router then reports that net as failed. The designs are always valid
input for `era_route.load_design`.
"""

from __future__ import annotations

import math
import random
from typing import Any, Protocol

__all__ = ["designs", "random_design", "generate", "RULES"]

#: (wire_width, spacing) pairs drawn from
RULES = ((0.4, 0.4), (0.3, 0.5))

LAYERS = ({"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]})

#: per-layer (width, spacing) drawn from with `per_layer` (width + spacing <= the pitch 1)
LAYER_RULES = ((0.2, 0.3), (0.3, 0.4), (0.4, 0.4), (0.45, 0.55), (0.3, 0.7))


class Source(Protocol):
    """The few random choices the generator needs."""

    def integer(self, lo: int, hi: int) -> int: ...  # inclusive
    def boolean(self, p: float = 0.5) -> bool: ...


class RandomSource:
    def __init__(self, rng: random.Random) -> None:
        self.rng = rng

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def boolean(self, p: float = 0.5) -> bool:
        return self.rng.random() < p


class HypothesisSource:
    def __init__(self, draw) -> None:
        from hypothesis import strategies as st

        self._st = st
        self.draw = draw

    def integer(self, lo: int, hi: int) -> int:
        return self.draw(self._st.integers(lo, hi))

    def boolean(self, p: float = 0.5) -> bool:
        # an integer draw keeps the requested bias and still shrinks towards False
        return self.draw(self._st.integers(0, 999)) < int(round(p * 1000))


def _rect_dist(a, b) -> float:
    """Euclidean distance between two boxes (x0, y0, x1, y1); 0 if they touch/overlap."""
    dx = max(a[0] - b[2], b[0] - a[2], 0.0)
    dy = max(a[1] - b[3], b[1] - a[3], 0.0)
    return math.hypot(dx, dy)


def generate(
    src: Source,
    *,
    size: tuple[int, int] = (20, 60),
    layers: tuple[int, int] = (1, 2),
    max_obstacles: int = 6,
    max_polygons: int = 0,
    max_nets: int = 8,
    pins: tuple[int, int] = (2, 4),
    obstacle_clearance: float = 1.2,
    net_separation: float = 3.0,
    margin: float = 1.0,
    name: str = "rand",
    per_layer: bool = False,
    eol: bool = False,
) -> dict[str, Any]:
    """One random design dict (see the module docstring)."""
    W = src.integer(*size)
    H = src.integer(*size)
    n_layers = src.integer(*layers)
    w, s = RULES[src.integer(0, len(RULES) - 1)]
    layer_defs = [dict(layer) for layer in LAYERS[:n_layers]]
    names = [layer["name"] for layer in layer_defs]
    design: dict[str, Any] = {
        "name": name,
        "units": "um",
        "die": [0, 0, W, H],
        "grid": {"pitch": 1.0},
        "rules": {"wire_width": w, "spacing": s, "via_cost": float(src.integer(1, 4))},
        "layers": layer_defs,
    }
    widths = [w] * n_layers
    if per_layer:
        for layer in layer_defs:
            if src.boolean(0.7):
                layer["width"], layer["spacing"] = LAYER_RULES[src.integer(0, len(LAYER_RULES) - 1)]
        widths = [layer.get("width", w) for layer in layer_defs]
    if n_layers == 2 and per_layer and src.boolean(0.5):
        lo, hi = widths[0] / 2.0, widths[1] / 2.0  # half widths: the metal is at least as wide
        dx, dy = src.integer(0, 2) / 10.0, src.integer(0, 2) / 10.0  # off-centre by up to 0.2
        c = min(lo, hi, 0.1)
        design["vias"] = [{"name": "V1", "gds": [15, 0],
                           "bottom": [-lo, -lo - dy, lo + dx, lo], "cut": [-c, -c, c, c],
                           "top": [-hi - dx, -hi, hi, hi + dy]}]
    elif n_layers == 2 and src.boolean(0.5):
        design["vias"] = [{"name": "V1", "gds": [15, 0], "size": max([w, 0.4, 0.5][src.integer(0, 2)], *widths)}]

    # obstacles: rects on a 0.1 um raster, a few on one layer only, some past the die edge
    obstacles = []  # (box, layer or None)
    for _ in range(src.integer(0, max_obstacles)):
        ow = src.integer(10, max(11, W * 10 // 3)) / 10.0
        oh = src.integer(10, max(11, H * 10 // 3)) / 10.0
        ox = src.integer(-10, W * 10) / 10.0
        oy = src.integer(-10, H * 10) / 10.0
        rect = (ox, oy, min(ox + ow, W + 1.0), min(oy + oh, H + 1.0))
        if rect[2] - rect[0] < 0.5 or rect[3] - rect[1] < 0.5:
            continue
        layer = names[src.integer(0, n_layers - 1)] if n_layers > 1 and src.boolean(0.4) else None
        obstacles.append((rect, layer))
    design["obstacles"] = [
        {"rect": list(r), **({"layer": lay} if lay is not None else {})} for r, lay in obstacles
    ]
    # polygons: triangles and L shapes with 45-degree or arbitrary edges; pins keep their
    # clearance from the polygon's bounding box
    for _ in range(src.integer(0, max_polygons)) if max_polygons else ():
        x, y = src.integer(0, W * 10) / 10.0, src.integer(0, H * 10) / 10.0
        a, b = src.integer(10, max(11, W * 10 // 4)) / 10.0, src.integer(10, max(11, H * 10 // 4)) / 10.0
        shape = src.integer(0, 2)
        if shape == 0:  # a right triangle: one 45-degree (or steeper) hypotenuse
            pts = [(x, y), (x + a, y), (x, y + b)]
        elif shape == 1:  # a triangle with an arbitrary-angle apex
            pts = [(x, y), (x + a, y + src.integer(0, 5) / 10.0), (x + src.integer(0, 10) * a / 10.0, y + b)]
        else:  # an L
            t = max(0.6, min(a, b) / 2.0)
            pts = [(x, y), (x + a, y), (x + a, y + t), (x + t, y + t), (x + t, y + b), (x, y + b)]
        pts = [(round(px, 2), round(py, 2)) for px, py in pts]
        layer = names[src.integer(0, n_layers - 1)] if n_layers > 1 and src.boolean(0.4) else None
        bbox = (min(p[0] for p in pts), min(p[1] for p in pts), max(p[0] for p in pts), max(p[1] for p in pts))
        obstacles.append((bbox, layer))
        design["obstacles"].append({"polygon": [list(p) for p in pts], **({"layer": layer} if layer else {})})

    def free(bbox, layer: str) -> bool:
        x0, y0, x1, y1 = bbox
        if x0 < margin or y0 < margin or x1 > W - margin or y1 > H - margin:
            return False
        return all(_rect_dist(bbox, r) >= obstacle_clearance
                   for r, lay in obstacles if lay is None or lay == layer)

    placed: list[tuple[tuple[float, float, float, float], int]] = []  # (bbox, net number)
    nets = []
    for ni in range(src.integer(2, max_nets)):
        net_pins, boxes = [], []
        for _ in range(src.integer(*pins)):
            for _try in range(8):
                layer = names[src.integer(0, n_layers - 1)]
                kind = src.integer(0, 5)
                if kind <= 2:  # point pin on a node
                    x, y = src.integer(0, W - 1) + 0.5, src.integer(0, H - 1) + 0.5
                    pin, bbox = {"at": [x, y]}, (x, y, x, y)
                elif kind <= 4:  # off-grid point pin (0.05 um raster)
                    x, y = src.integer(0, W * 20) / 20.0, src.integer(0, H * 20) / 20.0
                    pin, bbox = {"at": [x, y]}, (x, y, x, y)
                else:  # a pad of 0.6..2.5 um per side
                    pw, ph = src.integer(6, 25) / 10.0, src.integer(6, 25) / 10.0
                    x, y = src.integer(0, W * 10) / 10.0, src.integer(0, H * 10) / 10.0
                    bbox = (x, y, round(x + pw, 1), round(y + ph, 1))
                    pin = {"rect": list(bbox)}
                if not free(bbox, layer):
                    continue
                if any(_rect_dist(bbox, b) < net_separation for b, other in placed if other != ni):
                    continue
                if n_layers > 1 or src.boolean(0.3):
                    pin["layer"] = layer
                net_pins.append(pin)
                boxes.append(bbox)
                break
        if len(net_pins) >= 2:
            nets.append({"name": f"n{ni}", "pins": net_pins})
            placed.extend((b, ni) for b in boxes)
    design["nets"] = nets
    if eol:  # end-of-line rules whose width makes wire ends and via pads line ends
        for i, layer in enumerate(layer_defs):
            if src.boolean(0.7):
                lw, ls = layer.get("width", w), layer.get("spacing", s)
                pad = max([lw] + [max(r[2] - r[0], r[3] - r[1]) for v in design.get("vias", ())
                                  for r in ((v["bottom"], v["top"]) if "bottom" in v else ([0, 0, v["size"], v["size"]],))])
                layer["end_of_line"] = {"spacing": round(ls + src.integer(1, 4) / 10.0, 2),
                                        "width": round(pad + 0.05, 2), "within": src.integer(0, 3) / 20.0}
    return design


def random_design(seed: int | None = None, **kwargs: Any) -> dict[str, Any]:
    """A random design from `random.Random(seed)`; keyword arguments as for `generate`."""
    return generate(RandomSource(random.Random(seed)), **kwargs)


def designs(**kwargs: Any):
    """Hypothesis strategy of design dicts; keyword arguments as for `generate`."""
    from hypothesis import strategies as st

    @st.composite
    def _designs(draw):
        return generate(HypothesisSource(draw), **kwargs)

    return _designs()
