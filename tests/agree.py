"""Compare the native checker's report with the KLayout engine's, violation by violation."""

from __future__ import annotations

from era_route.check import CheckReport


def keys(report: CheckReport) -> dict[str, set]:
    """What identifies a violation in both engines: its kind, its nets and its layer."""
    return {
        "shorts": {frozenset((s.net_a, s.net_b)) for s in report.shorts},
        "spacing": {(frozenset((v.what_a, v.what_b)), v.layer) for v in report.spacing},
        "opens": {o.net for o in report.opens},
        "off_die": {(o.net, o.layer) for o in report.off_die},
        "width": {(v.net, v.layer) for v in report.width},
        "enclosure": {(v.net, v.layer) for v in report.enclosure},
        "cut_spacing": {(frozenset((v.net_a, v.net_b)), v.via) for v in report.cut_spacing},
        "min_area": {(v.net, v.layer) for v in report.min_area},
        "end_of_line": {(v.net, v.other, v.layer) for v in report.end_of_line},
        "unknown": {u.layer for u in report.unknown},
    }


def locations(report: CheckReport) -> dict[tuple, list[tuple[float, float]]]:
    out: dict[tuple, list[tuple[float, float]]] = {}
    for v, loc in zip(report.spacing, report.spacing_locations):
        out.setdefault(("spacing", frozenset((v.what_a, v.what_b)), v.layer), []).append(loc)
    for v in report.min_area:
        out.setdefault(("min_area", v.net, v.layer), []).append(v.location)
    for v in report.end_of_line:
        out.setdefault(("end_of_line", v.net, v.other, v.layer), []).append(v.location)
    for v in report.enclosure:
        out.setdefault(("enclosure", v.net, v.layer), []).append(v.location)
    return out


def differences(native: CheckReport, klayout: CheckReport, near: float = 1.0) -> list[str]:
    """Violations one engine reports and the other does not, and matching violations whose
    locations are more than `near` um apart. Empty when the engines agree."""
    a, b = keys(native), keys(klayout)
    out = []
    for kind in a:
        for k in sorted(a[kind] - b[kind], key=repr):
            out.append(f"{kind} {sorted(k, key=str) if isinstance(k, frozenset) else k}: native only")
        for k in sorted(b[kind] - a[kind], key=repr):
            out.append(f"{kind} {sorted(k, key=str) if isinstance(k, frozenset) else k}: klayout only")
    la, lb = locations(native), locations(klayout)
    marks = getattr(klayout, "markers", {})
    for k in sorted(set(la) & set(lb), key=repr):
        boxes = marks.get(k, [])
        for p in la[k]:
            close = min(abs(p[0] - q[0]) + abs(p[1] - q[1]) for q in lb[k]) <= near
            inside = any(b[0] - near <= p[0] <= b[2] + near and b[1] - near <= p[1] <= b[3] + near for b in boxes)
            if not (close or inside):
                out.append(f"{k}: native at {p}, klayout at {lb[k]}")
    return out


def mutate_gds(src, dst, seed: int, edits: int = 2) -> list[str]:
    """Write `src` to `dst` with `edits` random edits of named shapes (moved by up to 1.5 um
    each way, off the grid, or deleted): seeded violations of every kind. Returns what it did."""
    import random

    import klayout.db as db

    ly = db.Layout()
    ly.read(str(src))
    top = ly.top_cell()
    rng = random.Random(seed)
    done = []
    for _ in range(edits):
        shapes = [(li, s) for li in ly.layer_indexes() for s in top.shapes(li).each()
                  if s.property(1) is not None and not s.is_text()]
        if not shapes:
            break
        li, s = rng.choice(shapes)
        if rng.random() < 0.6:
            dx, dy = (rng.choice([-1, 1]) * rng.uniform(0, 1.5) for _ in range(2))
            done.append(f"moved {s} by ({dx:.3f}, {dy:.3f})")
            s.transform(db.DTrans(db.DVector(dx, dy)))
        else:
            done.append(f"deleted {s}")
            s.delete()
    ly.write(str(dst))
    return done
