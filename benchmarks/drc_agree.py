"""Route N fuzzed designs and check each layout (GDS and DEF) with both engines.

    python benchmarks/drc_agree.py [--n 200] [--seed 0] [--mutate] [--table] [--eol]

Prints one line per design that the native checker (era_route.check) and the KLayout engine
(era_route.drc) disagree on, and a total; exit 1 if any disagree. With --mutate, each routed
GDS is also checked with two of its shapes moved off the grid or deleted (tests/agree.py
`mutate_gds`): seeded violations of every kind. With --table, every layer gets a spacing
table (`TABLE_WIDTH` um wide shapes need `TABLE_EXTRA` um more than the layer's spacing), so
wide obstacles and wide polygons are judged by their width. With --eol, layers may carry
end-of-line rules (tests/designgen.py `eol=True`). Not part of pass/fail.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import era_route as er  # noqa: E402
from agree import differences, mutate_gds  # noqa: E402
from designgen import random_design  # noqa: E402
from era_route.drc import klayout_check  # noqa: E402

TABLE_WIDTH, TABLE_EXTRA = 1.5, 0.3  # um


def with_table(design: dict) -> dict:
    """The design with a spacing table on each layer: spacing + TABLE_EXTRA from TABLE_WIDTH on."""
    base = design["rules"]["spacing"]
    for layer in design["layers"]:
        s = layer.get("spacing", base)
        layer["spacing_table"] = {"widths": [0, TABLE_WIDTH], "lengths": [0], "spacings": [[s], [s + TABLE_EXTRA]]}
    return design


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mutate", action="store_true", help="also check each GDS with two shapes moved or deleted")
    ap.add_argument("--table", action="store_true", help="give every layer a spacing table")
    ap.add_argument("--eol", action="store_true", help="layers with end-of-line rules")
    args = ap.parse_args()
    bad = 0
    dirty = 0
    mutated_dirty = 0
    for k in range(args.seed, args.seed + args.n):
        raw = random_design(seed=k, size=(30, 50), max_nets=14, per_layer=True, max_polygons=2, eol=args.eol)
        d = er.load_design(with_table(raw) if args.table else raw)
        result = er.route(d)
        failed = [n.name for n in result.failed]
        with tempfile.TemporaryDirectory() as tmp:
            files = er.write_all(result, tmp, formats=("gds", "def"))
            rows = []
            for kind, native in (("GDS", er.check_gds(d, files["gds"], failed_nets=failed)),
                                 ("DEF", er.check_def(d, files["def"], [files["lef"]], failed_nets=failed))):
                ours = klayout_check(d, files[kind.lower()], [files["lef"]], failed_nets=failed)
                dirty += (not native.ok) + (not ours.ok)
                rows += [f"{kind} {x}" for x in differences(native, ours)]
            if args.mutate:
                mutate_gds(files["gds"], Path(tmp) / "mutated.gds", k)
                native = er.check_gds(d, Path(tmp) / "mutated.gds", failed_nets=failed)
                ours = klayout_check(d, Path(tmp) / "mutated.gds", failed_nets=failed)
                mutated_dirty += not native.ok
                rows += [f"mutated GDS {x}" for x in differences(native, ours)]
        if rows:
            bad += 1
            print(f"seed {k}: " + "; ".join(rows))
    print(f"{args.n} designs, {bad} with disagreements, {dirty} reports with violations"
          + (f"; {mutated_dirty} of {args.n} mutated layouts with violations" if args.mutate else ""))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
