"""``carlatune export RUN_DIR``: the tuned-gains file."""

from __future__ import annotations

from pathlib import Path

import click

from carlatune.export import FORMATS, export


@click.command("export")
@click.argument("run_dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Write to this file instead of stdout.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="yaml", show_default=True,
              help="yaml (feeds --baseline), json, csv, or st (IEC 61131-3 constants).")
def export_command(run_dir: Path, output: Path | None, fmt: str) -> None:
    """Write the tuned-gains file of a run: values with units, baseline, measured metrics
    of the recommended, best and baseline trials, provenance."""
    text, path = export(run_dir, fmt, output)
    if path is None:
        click.echo(text, nl=False)
    else:
        click.echo(f"wrote {path}", err=True)
