"""The command line: `era-route DESIGN.json`. A thin layer over the public API.

Exit codes: 0 every net routed; 1 some net failed (outputs still written); 2 bad input
(nothing written); 3 `--check` found violations; 4 internal error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

EXIT_OK, EXIT_FAILED_NETS, EXIT_BAD_INPUT, EXIT_CHECK_FAILED, EXIT_INTERNAL = 0, 1, 2, 3, 4

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  pretty_exceptions_enable=False,
                  help="Route a design with ERA* and write GDS, DEF/LEF, a report and a picture.")


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    typer.echo(f"era-route: error: {message}", err=True)
    raise typer.Exit(code)


@app.command(epilog="Exit codes: 0 every net routed, 1 some net failed (outputs written), 2 bad input "
                     "(nothing written), 3 --check found violations, 4 internal error.")
def main_command(
    design: Path = typer.Argument(..., help="Design file (JSON, format v1: see docs/design-format.md)."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Output directory [default: ./<name>_routed/]."),
    algorithm: str = typer.Option("era", "--algorithm", "-a", help="Search kernel: era, astar or ra."),
    order: str = typer.Option("hpwl", "--order",
                              help="Net order: hpwl (short first), -hpwl, name, file, pins."),
    formats: str = typer.Option("gds,def,json,svg", "--formats", help="Comma-separated: gds, def, json, svg."),
    check: bool = typer.Option(False, "--check", help="Verify the written GDS with the independent checker."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar and no table."),
) -> None:
    """Route DESIGN and write the results into the output directory."""
    try:
        _run(design, out, algorithm, order, formats, check, quiet)
    except typer.Exit:
        raise
    except MemoryError:
        _fail(f"{design}: out of memory (the grid is too fine for this machine: try a coarser "
              "grid.pitch)", EXIT_INTERNAL)
    except Exception as exc:  # a bug: say so in one line rather than with a traceback
        _fail(f"internal error while routing {design}: {type(exc).__name__}: {exc} "
              "(please report it with the design)", EXIT_INTERNAL)


def _run(design: Path, out: Path | None, algorithm: str, order: str, formats: str, check: bool,
         quiet: bool) -> None:
    import time

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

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

    t0 = time.perf_counter()
    try:
        model = er.load_design(design)
    except er.DesignError as exc:
        _fail(f"{design}: {exc}")
    except OSError as exc:
        _fail(f"{design}: {exc.strerror or exc}")
    t_load = time.perf_counter() - t0

    out_dir = out if out is not None else Path.cwd() / f"{model.name}_routed"
    if out_dir.exists() and not out_dir.is_dir():
        _fail(f"-o {out_dir}: exists and is not a directory")

    err = Console(stderr=True)
    progress = Progress(TextColumn("routing"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[net]}"),
                        TimeElapsedColumn(), console=err, disable=quiet or not err.is_terminal, transient=True)
    with progress:
        task = progress.add_task("route", total=len(model.nets), net="")

        def tick(done: int, total: int, net: er.NetResult) -> None:
            progress.update(task, completed=done, net=net.name)

        result = er.route(model, algorithm=algorithm, order=order, progress=tick)
    result.timings = {"load": t_load, **result.timings}

    t1 = time.perf_counter()
    try:
        written = er.write_all(result, out_dir, [f for f in wanted if f != "json"])
        result.timings["write"] = time.perf_counter() - t1
        if "json" in wanted:  # last, so that its timings include the write
            written.update(er.write_all(result, out_dir, ["json"]))
    except OSError as exc:
        _fail(f"cannot write into {out_dir}: {exc.strerror or exc}")

    if not quiet:
        er.print_summary(result, Console())
        for path in written.values():
            typer.echo(f"wrote {path}")

    failed = len(result.failed)
    if check:
        report = er.check_gds(model, written["gds"], failed_nets=[n.name for n in result.failed])
        typer.echo(report.summary())
        if not report.ok:
            raise typer.Exit(EXIT_CHECK_FAILED)
    if failed:
        if quiet:
            typer.echo(f"era-route: {failed} of {len(result.nets)} nets failed", err=True)
        raise typer.Exit(EXIT_FAILED_NETS)


def main() -> None:
    """Console-script entry point."""
    app(prog_name="era-route")


if __name__ == "__main__":
    main()
