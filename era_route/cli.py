"""The command line, a thin layer over the public API.

    era-route DESIGN.json [options]           route (the same as `era-route route DESIGN.json`)
    era-route DESIGN.def --lef TECH.lef ...   route a placed LEF/DEF design
    era-route check DESIGN.json ROUTED.gds    verify a routed layout independently
    era-route batch DESIGNS... -o DIR         route many designs on local processes or Dask

Exit codes: 0 success; 1 some net failed (outputs still written); 2 bad input (nothing
written); 3 the check found violations; 4 internal error; 130 interrupted (no partial
file; files already complete stay).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional

import typer
from typer.core import TyperGroup

EXIT_OK, EXIT_FAILED_NETS, EXIT_BAD_INPUT, EXIT_CHECK_FAILED, EXIT_INTERNAL = 0, 1, 2, 3, 4
EXIT_INTERRUPTED = 130  # the shell's code for SIGINT

EXIT_CODES = ("Exit codes: 0 every net routed, 1 some net failed (outputs written), 2 bad input "
              "(nothing written), 3 --check found violations, 4 internal error, 130 interrupted "
              "(no partial file).")


class _RouteByDefault(TyperGroup):
    """`era-route DESIGN ...` means `era-route route DESIGN ...`; a usage error (unknown
    option, missing argument, bad option value) is one line and exit 2, like bad input."""

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["route", *args]
        return super().parse_args(ctx, args)

    def main(self, *args: Any, standalone_mode: bool = True, **kwargs: Any) -> Any:
        import sys

        from typer._click import exceptions as click_exc

        try:
            code = super().main(*args, standalone_mode=False, **kwargs)
        except click_exc.ClickException as exc:
            if isinstance(exc, click_exc.NoArgsIsHelpError):  # bare `era-route`: the help
                typer.echo(exc.ctx.get_help())
                sys.exit(0)
            typer.echo(f"era-route: error: {' '.join(exc.format_message().split())}", err=True)
            sys.exit(exc.exit_code)
        except click_exc.Abort:
            typer.echo("era-route: error: interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(cls=_RouteByDefault, add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  pretty_exceptions_enable=False, context_settings={"help_option_names": ["-h", "--help"]},
                  help="Route designs with ERA* and verify routed layouts. "
                       "`era-route DESIGN.json` routes one design; see `era-route route --help`.")


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    typer.echo(f"era-route: error: {message}", err=True)
    raise typer.Exit(code)


def _interrupted() -> None:
    if _PROCESS:  # stopping now: a second Ctrl-C must not cut the exit short
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
    _fail("interrupted; nothing more was written", EXIT_INTERRUPTED)


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a Ctrl-C is behind `exc`: one that arrives during a call into compiled code
    (a Numba kernel) surfaces as SystemError "returned a result with an exception set",
    with the KeyboardInterrupt as its cause."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _guard(what: str, body: Callable[[], None]) -> None:
    """Run a command body; turn every unexpected failure into one line and an exit code."""
    try:
        body()
    except typer.Exit:
        raise
    except KeyboardInterrupt:
        _interrupted()
    except MemoryError:
        _fail(f"{what}: out of memory (the grid is too fine for this machine: try a coarser "
              "grid.pitch)", EXIT_INTERNAL)
    except Exception as exc:  # a bug: say so in one line rather than with a traceback
        if _caused_by_interrupt(exc):
            _interrupted()
        _fail(f"internal error while {what}: {type(exc).__name__}: {exc} "
              "(please report it with the design)", EXIT_INTERNAL)


def _load(design: Path, lef: list[Path] | None = None, layers: str | None = None, wiring: str | None = None,
          wrong_way_cost: int | None = None):
    import era_route as er

    if design.suffix.lower() == ".def" or lef:  # a placed LEF/DEF design (docs/lefdef.md)
        if design.suffix.lower() != ".def":
            _fail("--lef is for a DEF design (DESIGN.def)")
        if not lef:
            _fail(f"{design}: a DEF design needs its LEF files: --lef TECH.lef [--lef CELLS.lef ...]")
        chosen = None if layers is None else (int(layers) if layers.strip().isdigit()
                                              else [x.strip() for x in layers.split(",") if x.strip()])
        try:
            model = er.load_def(design, lef, layers=chosen, wrong_way_cost=wrong_way_cost,
                                **({"wiring": wiring} if wiring else {}))
        except er.DesignError as exc:
            _fail(f"{design}: {exc}")
        except OSError as exc:
            _fail(f"{design}: {exc.strerror or exc}")
        for line in model.warnings:  # what was not imported as such, one line each
            typer.echo(f"era-route: warning: {line}", err=True)
        return model
    if layers is not None:
        _fail("--layers is for a DEF design (DESIGN.def with --lef)")
    if wiring is not None:
        _fail("--wiring is for a DEF design (DESIGN.def with --lef)")
    if wrong_way_cost is not None:
        _fail("--wrong-way-cost is for a DEF design (a design file sets layers[i].wrong_way_cost)")
    try:
        return er.load_design(design)
    except er.DesignError as exc:
        _fail(f"{design}: {exc}")
    except OSError as exc:
        _fail(f"{design}: {exc.strerror or exc}")


def _positive(value: int | None, option: str) -> None:
    if value is not None and value <= 0:
        _fail(f"{option} must be a positive integer, got {value}")


# --------------------------------------------------------------------------- route


@app.command("route", epilog=EXIT_CODES)
def route_command(
    design: Path = typer.Argument(..., help="Design file (JSON, format v1: see docs/design-format.md)."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Output directory [default: ./<name>_routed/]."),
    algorithm: str = typer.Option("era", "--algorithm", "-a", help="Search kernel: era, astar or ra."),
    order: str = typer.Option("hpwl", "--order",
                              help="Net order: hpwl (short first), -hpwl, name, file, pins, constrained "
                                   "(fewest free nodes around the pins first), random (see --seed)."),
    seed: int = typer.Option(0, "--seed", help="Seed of --order random."),
    ripup: bool = typer.Option(True, "--ripup/--no-ripup", help="Rip up and reroute the nets in a failed net's way, then around routed nets' rule problems."),
    ripup_passes: int = typer.Option(3, "--ripup-passes", help="At most this many rip-up passes."),
    ripup_effort: float = typer.Option(
        10.0, "--ripup-effort", help="Rip-up expands at most this many times the nodes of the first pass "
                                     "(0 = no limit)."),
    ripup_net_effort: float = typer.Option(
        4.0, "--ripup-net-effort", help="Each failed net's rip-up trials expand at most this many times the "
                                        "nodes of the nets involved, in windows around it (0 = no per-net limit)."),
    cleanup: bool = typer.Option(True, "--cleanup/--no-cleanup", help="Shorten each path with the clean-up pass."),
    global_route: bool = typer.Option(
        False, "--global-route", help="Route every net on GCells first and search each net in its corridor "
                                      "first; writes the guides as <name>.guide (ISPD 2018 format)."),
    guide: Optional[Path] = typer.Option(
        None, "--guide", help="Route guides of another tool (ISPD 2018 / OpenROAD format): search each net "
                              "in its guide first."),
    formats: str = typer.Option("gds,def,json,svg", "--formats",
                                help="Comma-separated: gds (with its KLayout .lyp), def, json, svg, png "
                                     "(the die drawn by KLayout)."),
    check: bool = typer.Option(False, "--check", help="Verify the written GDS (and DEF) with the independent checker."),
    check_engine: str = typer.Option(
        "native", "--check-engine", help="The checker --check runs: native (Shapely), klayout (KLayout's DRC "
                                         "engine, era_route.drc) or both, as check --engine."),
    max_nodes: Optional[int] = typer.Option(
        None, "--max-nodes", help="Refuse grids with more nodes than this [default: what fits in 80% of "
                                  "the available memory]."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar and no table."),
    lef: Optional[list[Path]] = typer.Option(
        None, "--lef", help="For DESIGN.def: a LEF file (technology first, then cells); repeat it."),
    layers: Optional[str] = typer.Option(
        None, "--layers", help="For DESIGN.def: routing layers, a count from the lowest pin layer up or "
                               "comma-separated LEF names [default: see docs/lefdef.md]."),
    wiring: Optional[str] = typer.Option(
        None, "--wiring", help="For DESIGN.def: octilinear (45-degree moves on every layer) or manhattan "
                               "(each layer its LEF preferred direction only) [default: octilinear]."),
    wrong_way_cost: Optional[int] = typer.Option(
        None, "--wrong-way-cost", help="For DESIGN.def: a move across a layer's LEF direction costs this many "
                                       "times its length (with --wiring manhattan: allowed, not banned)."),
) -> None:
    """Route DESIGN and write GDS, DEF/LEF, a report and a picture into the output directory."""
    if ripup_passes < 0:
        _fail(f"--ripup-passes must be an integer >= 0, got {ripup_passes}")
    if not (ripup_effort >= 0) or ripup_effort == float("inf"):
        _fail(f"--ripup-effort must be a number >= 0, got {ripup_effort}")
    if not (ripup_net_effort >= 0) or ripup_net_effort == float("inf"):
        _fail(f"--ripup-net-effort must be a number >= 0, got {ripup_net_effort}")
    if guide is not None and global_route:
        _fail("--guide and --global-route exclude each other (a guide file is a global route)")
    if guide is not None and not guide.is_file():
        _fail(f"--guide {guide}: no such file")
    route_opts = dict(seed=seed, ripup=ripup, ripup_passes=ripup_passes, cleanup=cleanup,
                      ripup_effort=ripup_effort or None, ripup_net_effort=ripup_net_effort or None,
                      guides="global" if global_route else guide)
    _guard(f"routing {design}", lambda: _route(design, out, algorithm, order, formats, check, max_nodes, quiet,
                                               lef, layers, route_opts, wiring, wrong_way_cost, check_engine))


def _route(design: Path, out: Path | None, algorithm: str, order: str, formats: str, check: bool,
           max_nodes: int | None, quiet: bool, lef: list[Path] | None = None, layers: str | None = None,
           route_opts: dict | None = None, wiring: str | None = None, wrong_way_cost: int | None = None,
           check_engine: str = "native") -> None:
    import time

    import era_route as er

    if algorithm not in er.ALGORITHMS:
        _fail(f"--algorithm must be one of {', '.join(sorted(er.ALGORITHMS))}, got {algorithm!r}")
    if order not in er.ORDERS:
        _fail(f"--order must be one of {', '.join(er.ORDERS)}, got {order!r}")
    wanted = [f.strip() for f in formats.split(",") if f.strip()]
    bad = [f for f in wanted if f not in er.FORMATS]
    if bad or not wanted:
        _fail(f"--formats takes a comma-separated list of {', '.join(er.FORMATS)}, got {formats!r}")
    if check and "gds" not in wanted:
        _fail("--check reads the GDS back: add gds to --formats")
    if check_engine not in ("native", "klayout", "both"):
        _fail(f"--check-engine: expected native, klayout or both, got {check_engine!r}")
    _positive(max_nodes, "--max-nodes")

    with _Phases(quiet) as phases:
        phases("importing" if design.suffix.lower() == ".def" else "loading", 0, 0)
        t0 = time.perf_counter()
        model = _load(design, lef, layers, wiring, wrong_way_cost)
        t_load = time.perf_counter() - t0
        _route_loaded(model, design, out, t_load, algorithm, wanted, order, check, max_nodes, quiet, route_opts,
                      phases, check_engine)


class _Phases:
    """The progress display on stderr: one line that names the phase running (import,
    rasterise, first pass, each rip-up pass with its failed-net count, diagnosis, write,
    check) with its count when it has one, so a user always sees what is moving."""

    def __init__(self, quiet: bool) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        err = Console(stderr=True)
        self.progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[item]}"), TimeElapsedColumn(), console=err,
                                 disable=quiet or not err.is_terminal, transient=True)
        self.task = None
        self.label = None

    def __enter__(self) -> "_Phases":
        self.progress.__enter__()
        self.task = self.progress.add_task("", total=None, item="")
        return self

    def __exit__(self, *exc) -> None:
        if self.task is not None:
            self.task = None
            self.progress.__exit__(*exc)

    def __call__(self, label: str, done: int, total: int, item: str = "") -> None:
        """Phase `label` at done of total (total 0: a phase without a count)."""
        if self.task is None:
            return
        if label != self.label:
            self.label = label
            self.progress.reset(self.task, total=total or None, description=label, item=item)
        self.progress.update(self.task, completed=done, item=item)


def _route_loaded(model, design: Path, out: Path | None, t_load: float, algorithm: str, wanted: list[str],
                  order: str, check: bool, max_nodes: int | None, quiet: bool, route_opts: dict | None,
                  phases: _Phases, check_engine: str = "native") -> None:
    import era_route as er

    if isinstance((route_opts or {}).get("guides"), Path):
        from era_route.guides import read_guides

        try:
            route_opts = dict(route_opts, guides=read_guides(route_opts["guides"], model))
        except er.DesignError as exc:  # names the file and line
            _fail(str(exc) if str(exc).startswith("--guide") else f"--guide {exc}")
    out_dir = out if out is not None else Path.cwd() / f"{model.name}_routed"
    try:
        er.check_grid_size(model, max_nodes)
    except er.ResourceLimitError as exc:
        _fail(f"{design}: {exc}")
    import importlib

    # load the routing and writing modules (Numba kernels, KLayout) before the output folder
    # exists: a Ctrl-C inside Python's import machinery can be swallowed ("Exception
    # ignored") or misreported by CPython, and from here on the CLI must see every one
    er.route, er.write_all, er.check_gds  # noqa: B018 (lazy attributes: importing is the point)
    importlib.import_module("rich.progress")  # the progress bar's dataclasses, likewise
    _warm_kernels()  # and load (or compile) every kernel a route runs: a Ctrl-C inside Numba's
    # compiler or cache loader can be lost there as well
    created = _writable_dir(out_dir)
    try:
        _route_and_write(model, design, out_dir, t_load, algorithm, order, wanted, check, max_nodes, quiet,
                         route_opts, phases, check_engine)
    except BaseException:
        _remove_if_empty(created)  # an interrupted or failed run leaves no empty folders behind
        raise


_WARM_DESIGN = {
    "name": "warm", "die": [0, 0, 12, 12], "grid": {"pitch": 1.0}, "rules": {"wire_width": 0.3, "spacing": 0.3},
    "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
    "obstacles": [{"rect": [5.0, 0.0, 6.0, 9.0], "layer": "M1"}],
    "nets": [{"name": "a", "pins": [{"at": [2.5, 2.5]}, {"at": [9.5, 3.5], "layer": "M2"}, {"rect": [8.2, 8.2, 9.8, 9.8]}]}],
}


def _warm_kernels() -> None:
    """Route a tiny design in memory: every kernel of the search, rasterisation, halos and
    clean-up is loaded from Numba's cache (or compiled) before the output folder exists."""
    import era_route as er

    from era_route.floodk import warmup as flood_warmup
    from era_route.router import route  # the router itself, whatever er.route is patched to

    route(er.load_design(_WARM_DESIGN), ripup=False)
    flood_warmup()  # rip-up's pocket flood, which the tiny route does not reach


def _writable_dir(out_dir: Path) -> list[Path]:
    """Make sure `out_dir` can take files before routing; returns the folders it created."""
    import os

    created = []
    missing = [p for p in [out_dir, *out_dir.parents] if not p.exists()][::-1]
    probe = out_dir / f".era-route-probe-{os.getpid()}"
    try:
        if out_dir.exists() and not out_dir.is_dir():
            raise NotADirectoryError(20, "exists and is not a directory")
        for p in missing:
            p.mkdir()
            created.append(p)
        try:
            probe.write_bytes(b"")
        finally:  # also when Ctrl-C comes while the probe exists: it must not keep the folder
            probe.unlink(missing_ok=True)
    except OSError as exc:
        _remove_if_empty(created)
        _fail(f"-o {out_dir}: cannot write there: {exc.strerror or exc}")
    except BaseException:  # Ctrl-C right now: leave nothing behind either
        _remove_if_empty(created)
        raise
    return created


def _remove_if_empty(folders: list[Path]) -> None:
    for p in reversed(folders):
        try:
            p.rmdir()
        except OSError:
            return


def _route_and_write(model, design: Path, out_dir: Path, t_load: float, algorithm: str, order: str,
                     wanted: list[str], check: bool, max_nodes: int | None, quiet: bool,
                     route_opts: dict | None, phases: _Phases, check_engine: str = "native") -> None:
    import time

    from rich.console import Console

    import era_route as er

    def tick(done: int, total: int, net: er.NetResult) -> None:
        phases("routing", done, total, net.name)

    result = er.route(model, algorithm=algorithm, order=order, progress=tick, max_nodes=max_nodes,
                      phase=phases, **(route_opts or {}))
    result.timings = {"load": t_load, **result.timings}

    phases("writing", 0, 0)
    t1 = time.perf_counter()
    try:
        written = er.write_all(result, out_dir, [f for f in wanted if f != "json"])
        result.timings["write"] = time.perf_counter() - t1
        if "json" in wanted:  # last, so that its timings include the write
            written.update(er.write_all(result, out_dir, ["json"]))
    except OSError as exc:
        _fail(f"-o {out_dir}: cannot write there: {exc.strerror or exc}")

    reports = []  # (layout kind, engine, report)
    if check:  # every layout written, each read back on its own, by each engine asked for
        failed_names = [n.name for n in result.failed]
        imported = getattr(model, "imported", None)  # a LEF/DEF design: its DEF reads with the input LEFs
        lefs = [written["lef"]] if "lef" in written else list(imported.lef_paths) if imported else []
        kinds = ["GDS"] + (["DEF"] if "def" in written and lefs else [])
        engines = ["native", "klayout"] if check_engine == "both" else [check_engine]
        for kind in kinds:
            for engine in engines:
                phases(f"checking the {kind}" + (f" ({engine})" if len(engines) > 1 else ""), 0, 0)
                if engine == "native" and kind == "GDS":
                    rep = er.check_gds(model, written["gds"], failed_nets=failed_names)
                elif engine == "native":
                    rep = er.check_def(model, written["def"], lefs, failed_nets=failed_names)
                else:
                    from era_route.drc import klayout_check

                    rep = klayout_check(model, written[kind.lower()], lefs if kind == "DEF" else (),
                                        failed_nets=failed_names)
                reports.append((kind, engine, rep))
    phases.__exit__(None, None, None)  # the display ends before the summary prints

    if not quiet:
        er.print_summary(result, Console())
        for path in written.values():
            typer.echo(f"wrote {path}")

    failed = len(result.failed)
    if check:
        from era_route.rdb import write_rdb

        for kind, engine, report in reports:
            both = check_engine == "both"
            typer.echo(f"{kind} " + (f"{engine} " if both else "") + report.summary())
            checked = written[kind.lower()]
            # with both engines, the KLayout one's beside: <stem>.gds.klayout.lyrdb
            suffix = ".klayout.lyrdb" if both and engine == "klayout" else ".lyrdb"
            rdb_path = write_rdb(report, checked.with_name(checked.name + suffix), source=checked.name)
            if not quiet:
                typer.echo(f"wrote {rdb_path}")
        if not all(report.ok for _, _, report in reports):
            raise typer.Exit(EXIT_CHECK_FAILED)
    if failed:
        if quiet:
            typer.echo(f"era-route: {failed} of {len(result.nets)} nets failed", err=True)
        raise typer.Exit(EXIT_FAILED_NETS)


# --------------------------------------------------------------------------- check


@app.command("check", epilog="Exit codes: 0 clean, 2 bad input, 3 violations found, 4 internal error.")
def check_command(
    design: Path = typer.Argument(..., help="The design the layout was routed from (JSON, or a DEF with --lef)."),
    routed: Path = typer.Argument(..., help="The routed layout: .gds / .gds2 / .oas, or .def (with --lef)."),
    lef: Optional[list[Path]] = typer.Option(
        None, "--lef", help="LEF file(s) of a DEF design and of a DEF layout (a DEF design and a DEF layout "
                            "read the same ones) [default for a DEF layout of a JSON design: <DEF stem>.lef "
                            "beside it]."),
    report_file: Optional[Path] = typer.Option(
        None, "--report", help="The router's report.json: nets it lists as failed are not counted as opens."),
    limit: int = typer.Option(20, "--limit", min=0, help="Violations listed per kind."),
    cell: Optional[str] = typer.Option(
        None, "--cell", help="For a GDS/OASIS layout: the cell to check [default: its single top cell]."),
    rdb: Optional[Path] = typer.Option(
        None, "--rdb", help="Write the violations as a KLayout report database here "
                            "[default: ROUTED.lyrdb beside the layout, e.g. out.gds.lyrdb]."),
    no_rdb: bool = typer.Option(False, "--no-rdb", help="Write no report database."),
    engine: str = typer.Option("native", "--engine", help="native (Shapely), klayout (KLayout's DRC engine, "
                               "era_route.drc) or both (each report; violations if either finds any)."),
) -> None:
    """Check ROUTED against DESIGN for opens, shorts, spacing, width, enclosure, cut spacing,
    off-die copper and unnamed shapes; write the violations for KLayout's marker browser.

    The checker shares no code with the router: it reads the layout back with KLayout and
    rebuilds the copper with Shapely.
    """
    _guard(f"checking {routed}", lambda: _check(design, routed, lef or [], report_file, limit, cell, rdb, no_rdb,
                                                engine))


def _check(design: Path, routed: Path, lef: list[Path], report_file: Path | None, limit: int,
           cell: str | None = None, rdb: Path | None = None, no_rdb: bool = False, engine: str = "native") -> None:
    import json

    import era_route as er

    if engine not in ("native", "klayout", "both"):
        _fail(f"--engine: expected native, klayout or both, got {engine!r}")

    model = _load(design, lef if design.suffix.lower() == ".def" else None)  # a DEF design: the same LEFs
    if not routed.is_file():
        _fail(f"{routed}: no such file")
    failed: list[str] = []
    if report_file is not None:
        try:
            data = json.loads(report_file.read_text(encoding="utf-8"))
            failed = [str(n["name"]) for n in data.get("nets", []) if n.get("status") != "routed"]
        except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
            _fail(f"--report {report_file}: not an era-route report.json ({exc})")
    is_def = routed.suffix.lower() == ".def"
    lefs = (lef or [routed.with_suffix(".lef")]) if is_def else []
    if lef and not is_def and design.suffix.lower() != ".def":
        _fail("--lef is for a DEF design or a DEF layout")
    for f in lefs:
        if not f.is_file():
            _fail(f"--lef {f}: no such file (a DEF layout needs its LEF)")
    if cell is not None and is_def:
        _fail("--cell is for a GDS/OASIS layout (a DEF has one DESIGN)")
    if rdb is not None and no_rdb:
        _fail("--rdb and --no-rdb exclude each other")
    rdb_path = None if no_rdb else (rdb if rdb is not None else routed.with_name(routed.name + ".lyrdb"))
    if rdb_path is not None:
        if rdb_path.suffix.lower() != ".lyrdb":
            _fail(f"--rdb {rdb_path}: a KLayout report database is named *.lyrdb")
        if rdb_path.is_dir() or not rdb_path.parent.is_dir():
            _fail(f"--rdb {rdb_path}: " + ("is a directory" if rdb_path.is_dir() else "its folder does not exist"))
    reports = []
    try:
        if engine in ("native", "both"):
            if is_def:
                reports.append(("native", er.check_def(model, routed, lefs, failed_nets=failed)))
            else:
                reports.append(("native", er.check_gds(model, routed, failed_nets=failed, cell=cell)))
        if engine in ("klayout", "both"):
            from era_route.drc import klayout_check

            reports.append(("klayout", klayout_check(model, routed, lefs, failed_nets=failed, cell=cell)))
    except er.CheckError as exc:
        _fail(f"{routed}: {exc}")
    except RuntimeError as exc:  # KLayout's reader: the file is not what its name says
        _fail(f"{routed}: cannot read it: {str(exc).splitlines()[0]}")
    for name, report in reports:
        typer.echo((f"{name} " if engine == "both" else "") + report.summary(limit=limit))
    if rdb_path is not None:
        from era_route.rdb import write_rdb

        for name, report in reports:  # with both engines, the KLayout one's beside: ROUTED.klayout.lyrdb
            path = rdb_path if name == reports[0][0] else rdb_path.with_name(rdb_path.stem + ".klayout.lyrdb")
            try:
                write_rdb(report, path, source=routed.name)
                typer.echo(f"wrote {path}")
            except OSError as exc:
                typer.echo(f"era-route: warning: --rdb {path}: cannot write it: {exc.strerror or exc}", err=True)
    if not all(report.ok for _, report in reports):
        raise typer.Exit(EXIT_CHECK_FAILED)


# --------------------------------------------------------------------------- batch

BATCH_EXIT_CODES = ("Exit codes: 0 every design routed cleanly (or up to date), 1 some net failed, "
                    "2 some design had bad input (or the batch could not start: nothing routed), "
                    "4 a design crashed its worker; the highest applies (4 > 2 > 1), "
                    "130 interrupted.")


@app.command("batch", epilog=BATCH_EXIT_CODES)
def batch_command(
    designs: list[str] = typer.Argument(..., help="Design files, folders (every *.json in them) or glob "
                                                  "patterns (quoted)."),
    out: Path = typer.Option(Path("batch_routed"), "-o", "--out",
                             help="Output directory: DIR/<design file stem>/ per design, plus "
                                  "batch-summary.json and .csv."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="Local worker processes [default: the CPU count]."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                            help="Route on the Dask cluster at this address (tcp://host:port) "
                                                 "instead of local processes."),
    force: bool = typer.Option(False, "--force", help="Reroute designs whose outputs are up to date."),
    algorithm: str = typer.Option("era", "--algorithm", "-a", help="Search kernel: era, astar or ra."),
    order: str = typer.Option("hpwl", "--order", help="Net order, as for `era-route DESIGN` (see --seed)."),
    seed: int = typer.Option(0, "--seed", help="Seed of --order random."),
    ripup: bool = typer.Option(True, "--ripup/--no-ripup", help="Rip up and reroute the nets in a failed net's way, then around routed nets' rule problems."),
    ripup_passes: int = typer.Option(3, "--ripup-passes", help="At most this many rip-up passes."),
    cleanup: bool = typer.Option(True, "--cleanup/--no-cleanup", help="Shorten each path with the clean-up pass."),
    formats: str = typer.Option("gds,def,json,svg", "--formats",
                                help="Comma-separated: gds (with its KLayout .lyp), def, json, svg, png "
                                     "(the die drawn by KLayout)."),
    max_nodes: Optional[int] = typer.Option(
        None, "--max-nodes", help="Refuse grids with more nodes than this [default: what fits in 80% of "
                                  "the available memory]."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar, no per-design lines, no table "
                                                           "(problems are still reported on stderr)."),
) -> None:
    """Route many designs in parallel (local processes, or a Dask cluster with --scheduler).

    A design that fails (bad input, a crash) fails alone; the others are routed and
    written. Designs whose outputs are up to date are skipped unless --force.
    """
    if ripup_passes < 0:
        _fail(f"--ripup-passes must be an integer >= 0, got {ripup_passes}")
    route_opts = dict(seed=seed, ripup=ripup, ripup_passes=ripup_passes, cleanup=cleanup)
    _guard("routing the batch", lambda: _batch(designs, out, jobs, scheduler, force, algorithm, order, formats,
                                               max_nodes, quiet, route_opts))


def _batch(designs: list[str], out: Path, jobs: int | None, scheduler: str | None, force: bool, algorithm: str,
           order: str, formats: str, max_nodes: int | None, quiet: bool, route_opts: dict) -> None:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from era_route import batch as eb

    _positive(jobs, "--jobs")
    _positive(max_nodes, "--max-nodes")
    import era_route as er

    if algorithm not in er.ALGORITHMS:
        _fail(f"--algorithm must be one of {', '.join(sorted(er.ALGORITHMS))}, got {algorithm!r}")
    if order not in er.ORDERS:
        _fail(f"--order must be one of {', '.join(er.ORDERS)}, got {order!r}")
    wanted = [f.strip() for f in formats.split(",") if f.strip()]
    if not wanted or any(f not in er.FORMATS for f in wanted):
        _fail(f"--formats takes a comma-separated list of {', '.join(er.FORMATS)}, got {formats!r}")
    options = eb.BatchOptions(algorithm=algorithm, order=order, formats=tuple(wanted), max_nodes=max_nodes,
                              **route_opts)
    if scheduler is not None and jobs is not None:
        _fail("--jobs is for local processes: with --scheduler the cluster's workers decide")

    err = Console(stderr=True)
    progress = Progress(TextColumn("routing designs"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("{task.fields[last]}"), TimeElapsedColumn(), console=err,
                        disable=quiet or not err.is_terminal, transient=True)

    def line(o: eb.DesignOutcome) -> str:
        if o.status in ("bad-input", "crashed"):
            return f"{o.status:<11} {o.design}: {o.error}"
        return (f"{o.status:<11} {o.design}: {o.routed}/{o.nets} nets, {o.length_um:.1f} um, {o.vias} vias"
                + (f", {o.time_s:.2f} s" if o.status != "skipped" else ""))

    try:
        total = len(eb.expand_designs(designs))  # for the bar (route_batch expands them again)
    except eb.BatchError as exc:
        _fail(str(exc))
    with progress:
        task = progress.add_task("batch", total=total, last="")

        def on_result(o: eb.DesignOutcome, done: int, total: int) -> None:
            progress.update(task, completed=done, total=total, last=o.name)
            if not quiet:
                typer.echo(line(o))  # stdout; above the bar while it shows
            elif o.status in ("bad-input", "crashed"):
                typer.echo(f"era-route: {line(o)}", err=True)

        try:
            result = eb.route_batch(designs, out, jobs=jobs, scheduler=scheduler, force=force, options=options,
                                    on_result=on_result)
        except eb.BatchError as exc:
            _fail(str(exc))

    if not quiet:
        table = Table(title=f"batch: {len(result.outcomes)} designs in {result.wall_s:.1f} s")
        for col, right in (("design", False), ("status", False), ("nets", True), ("failed", True),
                           ("length um", True), ("vias", True), ("time s", True)):
            table.add_column(col, justify="right" if right else "left")
        for o in result.outcomes:
            table.add_row(o.name, o.status, str(o.nets), str(o.failed), f"{o.length_um:.1f}", str(o.vias),
                          f"{o.time_s:.2f}")
        Console().print(table)
        typer.echo(f"wrote {out / eb.SUMMARY_JSON}")
        typer.echo(f"wrote {out / eb.SUMMARY_CSV}")
    elif result.exit_code == EXIT_FAILED_NETS:
        failed = [o for o in result.outcomes if o.exit_code == EXIT_FAILED_NETS]
        typer.echo(f"era-route: {len(failed)} of {len(result.outcomes)} designs have failed nets", err=True)
    if result.exit_code:
        raise typer.Exit(result.exit_code)


_PROCESS = False  # set by main(): the CLI owns the process (and its signal handlers)


def main() -> None:
    """Console-script entry point."""
    global _PROCESS
    _PROCESS = True
    app(prog_name="era-route")


if __name__ == "__main__":
    main()
