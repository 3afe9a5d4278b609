"""Real placed designs: era-route against qrouter on ../shared/designs-real.

    python benchmarks/bench_real.py [--designs watchdog,gcd,ispd18_test1] [--no-qrouter]
                                    [--wiring octilinear,manhattan] [--out docs/bench/real_table.md]

For each design (DEF + LEF, see ../shared/designs-real/README.md) and each wiring mode, in a
fresh process: era_route.load_def (every LEF routing layer with its own rules, default grid,
docs/lefdef.md), era_route.route (its defaults: rip-up and clean-up on), then the GDS and
the routed DEF are written and both go through the independent checker
(era_route.check_gds, era_route.check_def with the design's LEFs). Reported: wall time of
load + route + write (the checks are timed apart), peak memory (max RSS of the process),
nets routed / failed, total wirelength and vias, the checks' verdicts. Manhattan wiring
(LEF preferred directions, wrong way banned) is the like-for-like comparison with qrouter;
octilinear shows what 45-degree wiring buys.

Wirelength and vias are counted the same way for both routers, from the NETS section of
each one's routed DEF (segment lengths, one via per via-name token; qrouter's extra
SPECIALNETS pin-tap stubs are counted apart, as "stub WL"). era-route's pin stubs are
ordinary NETS wiring, so they are in its WL.

qrouter: when `qrouter` is on PATH (Debian's package is 1.4.71), Watchdog is routed with
it in the same run with the README's settings (6 layers, via stack 1, the 14 keep-outs,
stage 1 then stage 2 at effort 100). qrouter 1.4 cannot read the two DEF 5.8 files as
they are (the README describes the rewrite its figures needed), so for gcd and
ispd18_test1 the table takes the README's qrouter figures (run B for ispd18_test1) and
says so in the "qrouter from" column.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
REAL = REPO.parent / "shared" / "designs-real"
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

DESIGNS = {
    "watchdog": ("watchdog/Watchdog_unroute.def", ["watchdog/osu018_stdcells.lef"]),
    "gcd": ("gcd_sky130/gcd_sky130.def", ["gcd_sky130/sky130hs.tlef", "gcd_sky130/sky130_fd_sc_hs_merged.lef"]),
    "ispd18_test1": ("ispd18_test1/ispd18_test1.input.def", ["ispd18_test1/ispd18_test1.input.lef"]),
}
# qrouter 1.4.90 figures from ../shared/designs-real/README.md (ispd18_test1: run B)
README_QROUTER = {
    "watchdog": dict(nets=33, failed=0, wall_s=0.02, rss_mb=2.7, wl=534.3, vias=147, stub_wl=1.0, hpwl=448.5),
    "gcd": dict(nets=411, failed=5, wall_s=457.5, rss_mb=71.1, wl=22796.6, vias=2872, stub_wl=21.5, hpwl=19604.7),
    "ispd18_test1": dict(nets=3152, failed=29, wall_s=198.4, rss_mb=211.5, wl=89791.5, vias=36470,
                         stub_wl=527.7, hpwl=62617.8),
}
WATCHDOG_KEEPOUTS = """\
obstruction -4.0 31.0 45.6 32.0 metal1
obstruction -4.0 -1.0 45.6 0.1 metal1
obstruction -4.0 -1.0 0.0 32.0 metal1
obstruction 42.4 -1.0 45.6 32.0 metal1
obstruction 0.0 31.0 42.4 32.0 metal3
obstruction 0.0 -1.0 42.4 0.1 metal3
obstruction 0.0 31.0 42.4 32.0 metal5
obstruction 0.0 -1.0 42.4 0.1 metal5
obstruction -4.0 0.1 0.0 31.0 metal2
obstruction 42.4 0.1 45.6 31.0 metal2
obstruction -4.0 0.1 0.0 31.0 metal4
obstruction 42.4 0.1 45.6 31.0 metal4
obstruction -4.0 0.1 0.0 31.0 metal6
obstruction 42.4 0.1 45.6 31.0 metal6
"""


# --------------------------------------------------------------------------------------
# DEF wiring measurement (the same for both routers)
# --------------------------------------------------------------------------------------
_TOK = re.compile(r'"[^"]*"|;|[^\s;]+')


def _section_items(text: str, name: str) -> list[list[str]]:
    m = re.search(rf"^\s*{name}\s+\d+\s*;", text, re.MULTILINE)
    if m is None:
        return []
    e = re.search(rf"^\s*END\s+{name}\b", text[m.end():], re.MULTILINE)
    body = text[m.end(): m.end() + (e.start() if e else len(text))]
    toks = [t for line in body.splitlines() for t in _TOK.findall(line.split("#", 1)[0])]
    items, cur = [], []
    for t in toks:
        if t == ";":
            if cur:
                items.append(cur)
            cur = []
        else:
            cur.append(t)
    return items


def wiring(text: str, units: int, special: bool = False, skip: set[str] = frozenset()) -> dict[str, tuple[float, int]]:
    """net -> (wire length um, vias) of the ROUTED/FIXED/COVER/NEW wiring in NETS (or SPECIALNETS)."""
    out: dict[str, tuple[float, int]] = {}
    for st in _section_items(text, "SPECIALNETS" if special else "NETS"):
        name = st[1] if len(st) > 1 and st[0] == "-" else ""
        if name in skip:
            continue
        length, vias, k, on = 0.0, 0, 0, False
        prev = None
        while k < len(st):
            t = st[k]
            up = t.upper()
            if up in ("ROUTED", "FIXED", "COVER", "NEW"):
                on, prev = True, None
                k += 2  # the layer
                if special and k < len(st) and re.fullmatch(r"[\d.]+", st[k]):
                    k += 1  # special wiring width
                continue
            if up == "+":
                if k + 1 < len(st) and st[k + 1].upper() not in ("ROUTED", "FIXED", "COVER"):
                    on = False
                k += 1
                continue
            if not on:
                k += 1
                continue
            if t == "(":
                j = st.index(")", k)
                vals = st[k + 1:j]
                x = prev[0] if vals[0] == "*" else float(vals[0])
                y = prev[1] if vals[1] == "*" else float(vals[1])
                if prev is not None:
                    length += ((x - prev[0]) ** 2 + (y - prev[1]) ** 2) ** 0.5
                prev = (x, y)
                k = j + 1
                continue
            if up in ("SHAPE", "STYLE", "MASK", "TAPER", "TAPERRULE", "VIRTUAL", "RECT"):
                k += 2
                continue
            vias += 1  # a via name
            k += 1
        if length or vias:
            out[name] = (length / units, vias)
    return out


def _units(text: str) -> int:
    m = re.search(r"UNITS\s+DISTANCE\s+MICRONS\s+(\d+)", text)
    return int(m.group(1)) if m else 1000


# --------------------------------------------------------------------------------------
# era-route, one design per process
# --------------------------------------------------------------------------------------
def run_era(key: str, out_dir: Path, ripup_time: float | None = None, mode: str = "octilinear") -> dict:
    import era_route as er
    from era_route.tech import Tech

    def_rel, lef_rel = DESIGNS[key]
    lefs = [REAL / x for x in lef_rel]
    t0 = time.perf_counter()
    design = er.load_def(REAL / def_rel, lefs, wiring=mode)
    t_load = time.perf_counter() - t0
    result = er.route(design, ripup_time_s=ripup_time)
    t_route = time.perf_counter() - t0 - t_load
    written = er.write_all(result, out_dir, ["gds", "def"])
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t1 = time.perf_counter()
    failed = [n.name for n in result.failed]
    report = er.check_gds(design, written["gds"], failed_nets=failed)
    def_report = er.check_def(design, written["def"], lefs, failed_nets=failed)
    t_check = time.perf_counter() - t1
    tech = Tech.of(design)
    text = written["def"].read_text()
    w = wiring(text, design.imported.units)
    skipped = len(design.imported.skipped_nets)
    return dict(
        design=key, nets=len(design.nets), skipped=skipped, routed=len(result.nets) - len(result.failed),
        failed=len(result.failed), failed_names=sorted(n.name for n in result.failed)[:40],
        wl=sum(v[0] for v in w.values()), vias=sum(v[1] for v in w.values()),
        wl_model=result.total_length, timings=dict(result.timings), wall_s=wall, load_s=t_load, route_s=t_route, check_s=t_check,
        rss_mb=rss, check_ok=report.ok and def_report.ok, check=report.summary(limit=3).splitlines()[0],
        def_check=def_report.summary(limit=3).splitlines()[0], wiring=mode,
        layers=[ly.name for ly in design.layers], pitch=design.grid.pitch,
        rules=[f"{ly.name} {ly.width:g}/{ly.spacing:g}" for ly in tech.layers],
        ripup=dict(passes=result.ripup.passes, accepted=result.ripup.accepted, stopped=result.ripup.stopped,
                   limit_s=ripup_time),
        warnings=list(design.warnings),
    )


# --------------------------------------------------------------------------------------
# qrouter (Watchdog, live)
# --------------------------------------------------------------------------------------
def run_qrouter_watchdog(work: Path) -> dict | None:
    exe = shutil.which("qrouter")
    if exe is None:
        return None
    wd = REAL / "watchdog"
    for f in wd.iterdir():
        shutil.copy(f, work / f.name)
        os.chmod(work / f.name, 0o644)
    (work / "route.cfg").write_text("lef osu018_stdcells.lef\nnum_layers 6\nvia_stack 1\n" + WATCHDOG_KEEPOUTS)
    (work / "run.tcl").write_text("read_config route.cfg\nread_def Watchdog_unroute.def\nstage1\n"
                                  "stage2 effort 100\nwrite_def Watchdog_qr.def\nquit\n")
    version = subprocess.run([exe, "-h"], capture_output=True, text=True).stdout.splitlines()[0]
    t0 = time.perf_counter()
    with open(work / "qrouter.log", "w") as fh:
        proc = subprocess.Popen([exe, "-nog", "-noc", "-s", "run.tcl"], cwd=work, stdout=fh,
                                stderr=subprocess.STDOUT)
        _, _, usage = os.wait4(proc.pid, 0)  # this child's own peak memory
    wall = time.perf_counter() - t0
    proc.returncode = 0
    rss = usage.ru_maxrss / 1024.0
    log = (work / "qrouter.log").read_text(errors="replace")
    out = work / "Watchdog_qr.def"
    if not out.is_file():
        return dict(error="qrouter wrote no DEF", log=log[-2000:])
    text = out.read_text()
    units = _units(text)
    w = wiring(text, units)
    stubs = wiring(text, units, special=True, skip={"vdd", "gnd"})
    m = re.search(r"Final: (\d+) failed routes", log)
    failed = int(m.group(1)) if m else (0 if "Final: No failed routes" in log else None)
    return dict(source=f"live ({version.strip()})", nets=33, failed=failed, wall_s=wall, rss_mb=rss,
                wl=sum(v[0] for v in w.values()), vias=sum(v[1] for v in w.values()),
                stub_wl=sum(v[0] for v in stubs.values()), wired=len(w))


# --------------------------------------------------------------------------------------
# table
# --------------------------------------------------------------------------------------
def table(rows: list[dict]) -> str:
    head = ("| design | wiring | signal nets | era-route routed / failed | era-route WL um | era-route vias | era-route wall s "
            "| era-route peak MB | check | qrouter from | qrouter failed | qrouter WL um (+stub) | qrouter vias "
            "| qrouter wall s | qrouter peak MB | WL era/qr | wall era/qr |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for r in rows:
        e, q = r["era"], r["qrouter"]
        same = e["failed"] + e["skipped_signal"] <= q["failed"]  # era-route routed at least as much
        wl_ratio = (f"{e['wl'] / (q['wl'] + q['stub_wl']):.2f}" if same and q.get("wl")
                    else "n/a (fewer nets routed)")
        t_ratio = e["wall_s"] / q["wall_s"] if q.get("wall_s") else float("nan")
        lines.append(
            f"| {r['design']} | {e.get('wiring', 'octilinear')} | {e['nets'] + e['skipped_signal']} | {e['routed']} / {e['failed'] + e['skipped_signal']} "
            f"| {e['wl']:.1f} | {e['vias']} | {e['wall_s']:.2f} | {e['rss_mb']:.0f} | "
            f"{'clean' if e['check_ok'] else 'FAILED'} | {q['source']} | {q['failed']} | "
            f"{q['wl']:.1f} (+{q['stub_wl']:.1f}) | {q['vias']} | {q['wall_s']:.2f} | {q['rss_mb']:.1f} | "
            f"{wl_ratio} | {t_ratio:.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", default=",".join(DESIGNS))
    ap.add_argument("--no-qrouter", action="store_true", help="Do not run qrouter (use the README's figures).")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "bench" / "real_table.md")
    ap.add_argument("--results", type=Path, default=REPO / "docs" / "bench" / "real_results.json",
                    help="Per-design results; a run replaces the rows of the designs it ran, the table "
                         "shows every design in the file.")
    ap.add_argument("--ripup-time", type=float, default=None,
                    help="Seconds of rip-up and reroute per design [default: no limit; a limit makes the "
                         "result depend on the machine's speed].")
    ap.add_argument("--wiring", default="octilinear,manhattan",
                    help="Wiring modes to run, comma-separated [default: both].")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # internal: route one design in this process
    ap.add_argument("--json", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        with tempfile.TemporaryDirectory() as tmp:
            res = run_era(args.one, Path(tmp), args.ripup_time, args.wiring)
        args.json.write_text(json.dumps(res))
        return
    if not REAL.is_dir():
        sys.exit(f"{REAL} is absent: nothing to benchmark")
    rows = []
    modes = [m.strip() for m in args.wiring.split(",") if m.strip()]
    for key, mode in [(k.strip(), m) for k in args.designs.split(",") if k.strip() for m in modes]:
        with tempfile.TemporaryDirectory() as tmp:
            js = Path(tmp) / "era.json"
            extra = [] if args.ripup_time is None else ["--ripup-time", str(args.ripup_time)]
            subprocess.run([sys.executable, __file__, "--one", key, "--wiring", mode, "--json", str(js), *extra],
                           check=True)
            era = json.loads(js.read_text())
            # signal nets the importer could not route at all count as failed (they are
            # in 'skipped' with power and single-terminal nets; only the unreachable ones)
            era["skipped_signal"] = sum(1 for w in era["warnings"] if re.match(r"net \S+ not routed:", w))
            q = None
            if key == "watchdog" and not args.no_qrouter:
                work = Path(tmp) / "qr"
                work.mkdir()
                q = run_qrouter_watchdog(work)
            if q is None or "error" in q:
                q = dict(README_QROUTER[key], source="README (1.4.90" + (", run B)" if key == "ispd18_test1" else ")"))
        rows.append(dict(design=key, wiring=mode, era=era, qrouter=q))
        print(f"{key} ({mode}): era-route {era['routed']}/{era['nets']} routed, {era['wl']:.1f} um, {era['vias']} vias, "
              f"{era['wall_s']:.2f} s, {era['rss_mb']:.0f} MB, GDS check: {era['check']}, DEF check: {era['def_check']}; "
              f"qrouter ({q['source']}) {q['failed']} failed, {q['wl']:.1f} um, {q['vias']} vias, {q['wall_s']:.2f} s",
              flush=True)
    stored = json.loads(args.results.read_text()) if args.results.is_file() else {}
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    for r in rows:
        stored[f"{r['design']}/{r['wiring']}"] = dict(r, run=stamp)
    args.results.parent.mkdir(parents=True, exist_ok=True)
    args.results.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")
    rows = [stored[f"{k}/{m}"] for k in DESIGNS for m in ("octilinear", "manhattan") if f"{k}/{m}" in stored]
    md = table(rows)
    notes = []
    for r in rows:
        e = r["era"]
        notes.append(f"* {r['design']}, {e.get('wiring', 'octilinear')} (run {r.get('run', '?')}): pitch {e['pitch']:g} um, "
                     f"width / spacing um {', '.join(e['rules'])}; load {e['load_s']:.2f} s, route "
                     f"{e['route_s']:.2f} s"
                     + (" (of which " + ", ".join(f"{k} {v:.2f} s" for k, v in e["timings"].items()) + ")"
                        if e.get("timings") else "")
                     + f", checks {e['check_s']:.2f} s (GDS: {e['check']}; DEF: {e['def_check']}); rip-up passes "
                     f"{e['ripup']['passes']}, accepted {e['ripup']['accepted']}, stopped by "
                     f"{e['ripup'].get('stopped', '?')}"
                     + (f" (limit {e['ripup']['limit_s']:g} s)" if e['ripup'].get('limit_s') else "")
                     + (f"; failed: {', '.join(e['failed_names'][:12])}" + (" ..." if e['failed'] > 12 else "")
                        if e["failed"] else "")
                     + (f"; not importable: {e['skipped_signal']} net(s) (pins on a layer not routed)"
                        if e["skipped_signal"] else ""))
    text = (f"# era-route vs qrouter on real placed designs\n\n"
            f"`python benchmarks/bench_real.py` on {platform.machine()} / Python {platform.python_version()}, "
            f"{os.cpu_count()} CPUs (shared machine). Wall = load + route + write GDS and routed DEF (check apart); "
            f"WL and vias counted from each router's routed DEF the same way; WL era/qr compares with qrouter's "
            f"NETS WL plus its stub WL.\n\n{md}\n\n" + "\n".join(notes) + "\n")
    print()
    print(md)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
