"""Real placed designs: era-route against qrouter on ../shared/designs-real.

    python benchmarks/bench_real.py [--designs watchdog,gcd,ispd18_test1,uart_i2c_usb_top,aes_cipher_top]
                                    [--no-qrouter | --qrouter-only] [--qrouter-timeout MIN] [--work DIR]
                                    [--wiring octilinear,manhattan] [--out docs/bench/real_table.md]

For each design (DEF + LEF, see ../shared/designs-real/README.md) and each wiring mode, in a
fresh process: era_route.load_def (every LEF routing layer with its own rules, default grid,
docs/lefdef.md), era_route.route (its defaults: rip-up and clean-up on), then the GDS and
the routed DEF are written and both go through the independent checker
(era_route.check_gds, era_route.check_def with the design's LEFs). Reported: wall time of
load + route + write (the checks are timed apart), peak memory (max RSS of the process),
nets routed / failed, total wirelength and vias, the checks' verdicts. Manhattan wiring
(LEF preferred directions, wrong way banned) is the like-for-like comparison with qrouter;
octilinear shows what 45-degree wiring buys. The default --designs are the three small ones;
uart_i2c_usb_top and aes_cipher_top are there to be named.

Wirelength and vias are counted the same way for both routers, from the NETS section of
each one's routed DEF (segment lengths, one via per via-name token; qrouter's extra
SPECIALNETS pin-tap stubs are counted apart, as "stub WL"). era-route's pin stubs are
ordinary NETS wiring, so they are in its WL.

qrouter (Debian's package is 1.4.71) runs live on every design, once per design, with the
settings the designs-real README gives for its runs (read_config with the LEF(s),
num_layers, via stack, read_def, stage1, stage2 effort 100, write_def; Watchdog's 14
keep-outs; ispd18_test1 with the README's run-B LEF copy, Metal1..Metal8 PITCH 0.2 0.19).
qrouter 1.4 cannot read the DEF 5.8 files as they are, so each gets an equivalent
qrouter-readable copy written into the work folder by benchmarks/qrouter_def.py (what it
changes and why: that module's docstring; `python benchmarks/qrouter_def.py DEF --lef ...`
checks a copy against the original through KLayout). Wall time, user CPU and peak memory are
the qrouter child's own (os.wait4). --qrouter-timeout (minutes, default 15) kills a run that
takes longer; the row then says "stopped at N min, M nets left" (M from qrouter's log:
in stage 1 the nets not yet routed, failed ones included; in stage 2 the nets remaining plus
those abandoned). Without qrouter on PATH, or with --no-qrouter, the table keeps the last live
qrouter figures stored for the design, else the README's.

Results are merged into --results (keys "design/wiring" for era-route runs, with the design's
qrouter figures beside them, "design/qrouter" for the last live qrouter run, and "_notes",
hand-written note lines for runs made outside this script, printed under the table): a run
replaces only what it ran, so `--qrouter-only` keeps the stored era-route rows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
REAL = REPO.parent / "shared" / "designs-real"
for _p in (REPO, HERE):  # era_route, and qrouter_def beside this file
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

DESIGNS = {
    "watchdog": ("watchdog/Watchdog_unroute.def", ["watchdog/osu018_stdcells.lef"]),
    "gcd": ("gcd_sky130/gcd_sky130.def", ["gcd_sky130/sky130hs.tlef", "gcd_sky130/sky130_fd_sc_hs_merged.lef"]),
    "ispd18_test1": ("ispd18_test1/ispd18_test1.input.def", ["ispd18_test1/ispd18_test1.input.lef"]),
    "uart_i2c_usb_top": ("uart_i2c_usb_top/uart_i2c_usb_top.def", ["uart_i2c_usb_top/sky130hd.lef"]),
    "aes_cipher_top": ("aes_cipher_top/aes_cipher_top.def",
                       ["aes_cipher_top/Nangate45_tech.lef", "aes_cipher_top/Nangate45_stdcell.lef"]),
}
SMALL = ("watchdog", "gcd", "ispd18_test1")  # the default --designs; the large two take 15+ min each
# qrouter 1.4.90 figures from ../shared/designs-real/README.md (ispd18_test1: run B), the
# fallback when qrouter is not installed or not run
README_QROUTER = {
    "watchdog": dict(nets=33, failed=0, wall_s=0.02, rss_mb=2.7, wl=534.3, vias=147, stub_wl=1.0, hpwl=448.5),
    "gcd": dict(nets=411, failed=5, wall_s=457.5, rss_mb=71.1, wl=22796.6, vias=2872, stub_wl=21.5, hpwl=19604.7),
    "ispd18_test1": dict(nets=3152, failed=29, wall_s=198.4, rss_mb=211.5, wl=89791.5, vias=36470,
                         stub_wl=527.7, hpwl=62617.8),
    "uart_i2c_usb_top": dict(nets=7624, failed=None, left=1361, stopped=True, wall_s=750.0, rss_mb=237.0,
                             wl=None, vias=None, stub_wl=None, hpwl=292422.4),
    "aes_cipher_top": dict(nets=18908, failed=None, wall_s=None, rss_mb=None, wl=None, vias=None, stub_wl=None,
                           hpwl=463557.6),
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
# qrouter settings per design, as the designs-real README states its runs: layers, via stack,
# keep-outs, power nets (their SPECIALNETS are not counted as stubs), the router-only LEF pitch
# copy (ispd18_test1 run B), the number of signal nets to route
QROUTER = {
    "watchdog": dict(layers=6, stack=1, keepouts=WATCHDOG_KEEPOUTS, power=("vdd", "gnd"), rewrite=False,
                     signal_nets=33),
    "gcd": dict(layers=6, stack=6, power=("VDD", "VSS"), signal_nets=411),
    "ispd18_test1": dict(layers=9, stack=9, lef_pitch={f"Metal{i}": (0.2, 0.19) for i in range(1, 9)},
                         signal_nets=3152),
    "uart_i2c_usb_top": dict(layers=6, stack=6, power=("vccd1", "vssd1"), signal_nets=7624),
    "aes_cipher_top": dict(layers=10, stack=10, power=("VDD", "VSS"), signal_nets=18908),
}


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
# qrouter, live on every design
# --------------------------------------------------------------------------------------
def _qrouter_script(key: str, def_name: str, lef_names: list[str]) -> tuple[str, str]:
    """(route.cfg, run.tcl) text: the README's settings for this design."""
    cfg = QROUTER[key]
    # 'via stack N': 1.4.71 ignores 'via_stack N' (the old Watchdog run had it, and so stacked vias)
    text = "".join(f"lef {n}\n" for n in lef_names) + f"num_layers {cfg['layers']}\nvia stack {cfg['stack']}\n"
    text += cfg.get("keepouts", "")
    # one write_def, at the end: a write_def between the stages empties the routes of the next
    # one (1.4.71, seen on Watchdog), so a run stopped by the time cap has no DEF to measure
    tcl = (f"read_config route.cfg\nread_def {def_name}\nstage1\nstage2 effort 100\n"
           f"write_def {key}_qr.def\nquit\n")
    return text, tcl


def _qrouter_progress(log: str) -> dict:
    """Stage reached, stage-1 failures and the nets still unrouted, read from qrouter's log."""
    stage1 = re.search(r"Progress: Stage 1 total routes completed: \d+\s*\n(?:Failed net routes: (\d+)|No failed routes!)", log)
    remaining = re.findall(r"^Nets remaining: (\d+)", log, re.MULTILINE)
    if stage1 is None:  # still in stage 1, whose count includes the nets it failed (it ends at their number)
        return dict(stage=1, stage1_failed=None, left=int(remaining[-1]) if remaining else None)
    s1 = int(stage1.group(1) or 0)
    tail = log[stage1.end():]
    later = re.findall(r"^Nets remaining: (\d+)", tail, re.MULTILINE)
    # stage 2 counts down only the nets it still tries; those it abandons are failed for good
    abandoned = set(re.findall(r"^Failure on net (\S+?):\s+Abandoning", tail, re.MULTILINE))
    return dict(stage=2, stage1_failed=s1, left=(int(later[-1]) if later else s1) + len(abandoned))


def run_qrouter(key: str, work: Path, timeout_s: float | None = None) -> dict | None:
    """Route one design with qrouter in WORK; None when qrouter is not installed.

    DEF 5.8 designs get a qrouter-readable copy (benchmarks/qrouter_def.py); Watchdog's DEF 5.6
    goes in as it is. Wall time, user CPU and peak memory are the qrouter child's own
    (os.wait4). With TIMEOUT_S the child is killed when it runs longer, and the result says
    where it was stopped and how many nets were still unrouted.
    """
    exe = shutil.which("qrouter")
    if exe is None:
        return None
    from qrouter_def import write_qrouter_copy

    def_rel, lef_rel = DESIGNS[key]
    cfg = QROUTER[key]
    src_def, src_lefs = REAL / def_rel, [REAL / x for x in lef_rel]
    counts: dict[str, int] = {}
    if cfg.get("rewrite", True):
        def_path, lef_paths, counts = write_qrouter_copy(src_def, src_lefs, work, cfg.get("lef_pitch"))
    else:
        def_path, lef_paths = work / src_def.name, [work / p.name for p in src_lefs]
        for a, b in zip([src_def, *src_lefs], [def_path, *lef_paths]):
            b.write_bytes(a.read_bytes())
    route_cfg, tcl = _qrouter_script(key, def_path.name, [p.name for p in lef_paths])
    (work / "route.cfg").write_text(route_cfg)
    (work / "run.tcl").write_text(tcl)
    version = subprocess.run([exe, "-h"], capture_output=True, text=True).stdout.splitlines()[0]
    t0 = time.perf_counter()
    with open(work / "qrouter.log", "w") as fh:
        proc = subprocess.Popen([exe, "-nog", "-noc", "-s", "run.tcl"], cwd=work, stdout=fh,
                                stderr=subprocess.STDOUT)
        timer = threading.Timer(timeout_s, proc.kill) if timeout_s else None
        if timer:
            timer.start()
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own peak memory and CPU time
        if timer:
            timer.cancel()
    stopped = timer is not None and os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
    wall = time.perf_counter() - t0
    run = dict(source=f"live ({version.strip()})", wall_s=wall, user_s=usage.ru_utime,
               rss_mb=usage.ru_maxrss / 1024.0, rewrite=counts, stopped=stopped,
               exit=os.waitstatus_to_exitcode(status))
    return measure_qrouter(key, work, run)


def measure_qrouter(key: str, work: Path, run: dict) -> dict:
    """qrouter's figures from its log and routed DEF in WORK; RUN holds what the run itself measured
    (source, wall_s, user_s, rss_mb, rewrite, stopped, exit)."""
    cfg = QROUTER[key]
    log = (work / "qrouter.log").read_text(errors="replace")
    base = dict(run, nets=cfg["signal_nets"], layers=cfg["layers"], stack=cfg["stack"],
                lef_pitch=bool(cfg.get("lef_pitch")), no_taps=len(re.findall(r"has no taps", log)),
                **_qrouter_progress(log))
    out = work / f"{key}_qr.def"
    if run["stopped"] or not out.is_file():
        base.update(failed=None, wl=None, vias=None, stub_wl=None, wired=None)
        if not run["stopped"]:
            base["error"] = "qrouter wrote no DEF: " + " | ".join(log.strip().splitlines()[-3:])
        return base
    text = out.read_text(errors="replace")
    units = _units(text)
    w = wiring(text, units)
    power = set(cfg.get("power", ()))
    stubs = {}
    for body in _specialnets_sections(text):
        stubs.update(wiring(body, units, special=True, skip=power))
    # "Final: No failed routes!" or "Final: Failed net routes: N", then "List of failed nets follows:"
    m = re.search(r"^Final: (?:Failed net routes: (\d+)|No failed routes)", log, re.MULTILINE)
    failed = None if m is None else int(m.group(1) or 0)
    listed = re.search(r"^List of failed nets follows:\n((?:[ \t]+\S+\n)*)", log[m.end():] if m else "", re.MULTILINE)
    failed_names = sorted(listed.group(1).split()) if listed else []
    base.update(failed=failed, wl=sum(v[0] for v in w.values()), vias=sum(v[1] for v in w.values()),
                stub_wl=sum(v[0] for v in stubs.values()), wired=len([n for n in w if n not in power]),
                failed_names=failed_names[:40])
    return base


def _specialnets_sections(text: str) -> list[str]:
    """Each SPECIALNETS section of a DEF as a text of its own (qrouter appends one with its
    pin-tap stubs, and for DEF 5.8 input leaves it without END SPECIALNETS)."""
    starts = [m.start() for m in re.finditer(r"^\s*SPECIALNETS\s+\d+\s*;", text, re.MULTILINE)]
    parts = []
    for i, a in enumerate(starts):
        b = starts[i + 1] if i + 1 < len(starts) else len(text)
        body = text[a:b]
        nets = re.search(r"^\s*(END\s+DESIGN|NETS\s+\d+\s*;)", body, re.MULTILINE)
        parts.append(body[:nets.start()] if nets else body)
    return parts


def _qrouter_row(q: dict) -> str:
    """The 'qrouter failed' cell: failed nets, or where a capped run was stopped."""
    if q.get("error"):
        return "error (see the notes)"
    if q.get("stopped"):
        return f"stopped at {q['wall_s'] / 60:.1f} min, {q['left']} nets left"
    return "not run" if q.get("failed") is None else str(q["failed"])


# --------------------------------------------------------------------------------------
# table
# --------------------------------------------------------------------------------------
def _f(v, fmt: str) -> str:
    return "n/a" if v is None else format(v, fmt)


def table(rows: list[dict]) -> str:
    """The markdown table: one row per era-route run (design, wiring), with the design's qrouter
    figures beside it; a design with no era-route run gets one row of qrouter figures."""
    head = ("| design | wiring | signal nets | era-route routed / failed | era-route WL um | era-route vias | era-route wall s "
            "| era-route peak MB | check | qrouter from | qrouter failed | qrouter WL um (+stub) | qrouter vias "
            "| qrouter wall s | qrouter peak MB | WL era/qr | wall era/qr |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for r in rows:
        e, q = r.get("era"), r["qrouter"]
        q_wl = "n/a" if q.get("wl") is None else f"{q['wl']:.1f} (+{q['stub_wl']:.1f})"
        q_cells = (f"{q['source']} | {_qrouter_row(q)} | {q_wl} | {_f(q.get('vias'), 'd')} | "
                   f"{_f(q.get('wall_s'), '.2f')} | {_f(q.get('rss_mb'), '.1f')}")
        if e is None:
            lines.append(f"| {r['design']} | - | {q['nets']} | not run | | | | | | {q_cells} | | |")
            continue
        q_failed = q.get("left") if q.get("stopped") else q.get("failed")
        same = q_failed is not None and e["failed"] + e["skipped_signal"] <= q_failed  # era routed as much
        if q.get("wl") is None or q_failed is None:
            wl_ratio = "n/a"
        else:
            wl_ratio = f"{e['wl'] / (q['wl'] + q['stub_wl']):.2f}" if same else "n/a (fewer nets routed)"
        t_ratio = _f(e["wall_s"] / q["wall_s"] if q.get("wall_s") else None, ".2f")
        lines.append(
            f"| {r['design']} | {e.get('wiring', 'octilinear')} | {e['nets'] + e['skipped_signal']} | {e['routed']} / {e['failed'] + e['skipped_signal']} "
            f"| {e['wl']:.1f} | {e['vias']} | {e['wall_s']:.2f} | {e['rss_mb']:.0f} | "
            f"{'clean' if e['check_ok'] else 'FAILED'} | {q_cells} | {wl_ratio} | {t_ratio} |")
    return "\n".join(lines)


def _era_note(r: dict) -> str:
    e = r["era"]
    return (f"* {r['design']}, {e.get('wiring', 'octilinear')} (run {r.get('run', '?')}): pitch {e['pitch']:g} um, "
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


def _qrouter_note(key: str, q: dict, run: str) -> str:
    if not q["source"].startswith("live"):
        return f"* qrouter on {key}: {q['source']} figures (../shared/designs-real/README.md)"
    rw = q.get("rewrite") or {}
    how = ("DEF as it is" if not rw else
           "qrouter-readable copy (benchmarks/qrouter_def.py: " + ", ".join(f"{k} {v}" for k, v in rw.items()) + ")")
    if q.get("lef_pitch"):
        how += ", router-only LEF copy with Metal1..Metal8 PITCH 0.2 0.19 (README run B)"
    text = (f"* qrouter on {key} (run {run}): {q['source']}, {q['layers']} layers, via stack {q['stack']}, "
            f"stage1 + stage2 effort 100; {how}; wall {q['wall_s']:.1f} s, user CPU {q.get('user_s', 0):.1f} s, "
            f"peak {q['rss_mb']:.1f} MB; stage-1 failed {_f(q.get('stage1_failed'), 'd')}")
    if q.get("stopped"):
        text += f"; stopped by the time cap in stage {q['stage']}, {q['left']} nets left"
    elif q.get("failed") is not None:
        text += (f"; final failed {q['failed']}, nets wired {q['wired']} / {q['nets']}"
                 + (f" (failed: {', '.join(q['failed_names'])})" if q.get("failed_names") else ""))
    if q.get("no_taps"):
        text += f"; {q['no_taps']} 'has no taps' pin-access errors"
    if q.get("error"):
        text += f"; {q['error']}"
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", default=",".join(SMALL),
                    help=f"Comma-separated, of {', '.join(DESIGNS)} [default: {','.join(SMALL)}].")
    grp = ap.add_mutually_exclusive_group()
    grp.add_argument("--no-qrouter", action="store_true",
                     help="Do not run qrouter (the table keeps the stored live qrouter rows, else the README's figures).")
    grp.add_argument("--qrouter-only", action="store_true",
                     help="Run qrouter only (skip era-route); the stored era-route rows are kept.")
    ap.add_argument("--qrouter-timeout", type=float, default=15.0, metavar="MIN",
                    help="Stop qrouter after this many minutes and report the nets left [default: 15; 0 = no cap].")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "bench" / "real_table.md")
    ap.add_argument("--results", type=Path, default=REPO / "docs" / "bench" / "real_results.json",
                    help="Per-design results; a run replaces the rows of the designs it ran, the table "
                         "shows every design in the file.")
    ap.add_argument("--work", type=Path, default=None,
                    help="Keep qrouter's work folders (rewritten DEF, log, routed DEF) under this folder "
                         "[default: a temporary folder].")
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
    keys = [k.strip() for k in args.designs.split(",") if k.strip()]
    modes = [m.strip() for m in args.wiring.split(",") if m.strip()]
    for k in keys:
        if k not in DESIGNS:
            ap.error(f"--designs: unknown design {k!r} (known: {', '.join(DESIGNS)})")
    for m in modes:
        if m not in ("octilinear", "manhattan"):
            ap.error(f"--wiring: unknown mode {m!r} (octilinear, manhattan)")
    if args.qrouter_timeout < 0:
        ap.error("--qrouter-timeout: must be >= 0 minutes")
    if not REAL.is_dir():
        sys.exit(f"{REAL} is absent: nothing to benchmark")
    if args.qrouter_only and shutil.which("qrouter") is None:
        sys.exit("--qrouter-only: qrouter is not on PATH (apt-get install qrouter)")
    stored = json.loads(args.results.read_text()) if args.results.is_file() else {}
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    timeout_s = args.qrouter_timeout * 60 or None
    for key in keys:
        q = None
        if not args.no_qrouter:
            with tempfile.TemporaryDirectory() as tmp:
                work = (args.work / key) if args.work else Path(tmp)
                work.mkdir(parents=True, exist_ok=True)
                q = run_qrouter(key, work, timeout_s)
            if q is not None:
                stored[f"{key}/qrouter"] = dict(design=key, qrouter=q, run=stamp)
                for r in stored.values():  # the era-route rows of this design get the new figures
                    if isinstance(r, dict) and r.get("design") == key and "era" in r:
                        r["qrouter"] = q
                print(f"{key}: qrouter ({q['source']}) {_qrouter_row(q)}{'' if q.get('stopped') else ' failed'}, WL {_f(q['wl'], '.1f')} um "
                      f"(+{_f(q['stub_wl'], '.1f')} stub), {_f(q['vias'], 'd')} vias, {q['wall_s']:.1f} s wall, "
                      f"{q['user_s']:.1f} s user, {q['rss_mb']:.1f} MB peak", flush=True)
        if q is None:
            live = stored.get(f"{key}/qrouter")
            q = live["qrouter"] if live else dict(
                README_QROUTER[key], source="README (1.4.90" + (", run B)" if key == "ispd18_test1" else ")"))
        if args.qrouter_only:
            continue
        for mode in modes:
            with tempfile.TemporaryDirectory() as tmp:
                js = Path(tmp) / "era.json"
                extra = [] if args.ripup_time is None else ["--ripup-time", str(args.ripup_time)]
                subprocess.run([sys.executable, __file__, "--one", key, "--wiring", mode, "--json", str(js), *extra],
                               check=True)
                era = json.loads(js.read_text())
            # signal nets the importer could not route at all count as failed (they are
            # in 'skipped' with power and single-terminal nets; only the unreachable ones)
            era["skipped_signal"] = sum(1 for w in era["warnings"] if re.match(r"net \S+ not routed:", w))
            stored[f"{key}/{mode}"] = dict(design=key, wiring=mode, era=era, qrouter=q, run=stamp)
            print(f"{key} ({mode}): era-route {era['routed']}/{era['nets']} routed, {era['wl']:.1f} um, {era['vias']} vias, "
                  f"{era['wall_s']:.2f} s, {era['rss_mb']:.0f} MB, GDS check: {era['check']}, DEF check: {era['def_check']}",
                  flush=True)
    args.results.parent.mkdir(parents=True, exist_ok=True)
    args.results.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")
    rows, notes = [], []
    for k in DESIGNS:
        era_rows = [stored[f"{k}/{m}"] for m in ("octilinear", "manhattan") if f"{k}/{m}" in stored]
        live = stored.get(f"{k}/qrouter")
        if live:
            for r in era_rows:
                r["qrouter"] = live["qrouter"]
        rows += era_rows or ([dict(design=k, qrouter=live["qrouter"])] if live else [])
        notes += [_era_note(r) for r in era_rows]
        if live:
            notes.append(_qrouter_note(k, live["qrouter"], live.get("run", "?")))
    notes += stored.get("_notes", [])  # hand-written lines (runs made outside this script), kept as they are
    md = table(rows)
    text = (f"# era-route vs qrouter on real placed designs\n\n"
            f"`python benchmarks/bench_real.py` on {platform.machine()} / Python {platform.python_version()}, "
            f"{os.cpu_count()} CPUs (shared machine). Wall = load + route + write GDS and routed DEF (check apart); "
            f"WL and vias counted from each router's routed DEF the same way; WL era/qr compares with qrouter's "
            f"NETS WL plus its stub WL. qrouter runs live on every design (`--qrouter-only` reruns it alone), "
            f"the DEF 5.8 designs through the qrouter-readable copy of benchmarks/qrouter_def.py.\n\n{md}\n\n"
            + "\n".join(notes) + "\n")
    print()
    print(md)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
