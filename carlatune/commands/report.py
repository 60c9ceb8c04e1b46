"""``carlatune report RUN_DIR``: plots and a self-contained HTML page of a run."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("report")
@click.argument("run_dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("-o", "--output", "out_dir", type=click.Path(path_type=Path, file_okay=False),
              default=None, help="Folder for the plots and page (default: RUN_DIR/report).")
def report_command(run_dir: Path, out_dir: Path | None) -> None:
    """Plot a run (reward, parameters and policy, densities, ESCARLA phases, signals) and
    write report.html with the plots embedded. Works on an interrupted run too. Needs
    matplotlib: pip install 'carlatune[plot]'."""
    # imported here so that the rest of the command line never pays for matplotlib
    from carlatune.report import build_report

    for path in build_report(run_dir, out_dir):
        click.echo(str(path))
