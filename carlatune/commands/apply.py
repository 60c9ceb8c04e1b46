"""``carlatune apply RUN_DIR``: click glue over :mod:`carlatune.apply`."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from carlatune.commands import addressing
from carlatune.commands.confirm import confirm_write

if TYPE_CHECKING:
    from carlatune.apply import Plan, Row


@click.command("apply")
@click.argument("run_dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--undo", is_flag=True,
              help="Put back what the machine held before the last apply.")
@click.option("--yes", "-y", is_flag=True, help="Do not ask before writing.")
@click.option("--force", is_flag=True,
              help="Apply also a run with no verification trial, or one whose tuned values "
                   "did not beat the baseline (then the baseline values, as its gains file "
                   "recommends).")
@addressing.options
def apply_command(run_dir: Path, undo: bool, yes: bool, force: bool, **flags: Any) -> None:
    """Write a run's recommended values into the machine (every channel they write,
    derived values too), ramped, read back and journaled; --undo puts back what the
    machine held before. The driver is the run's, at the address it ran at; the address
    flags override that."""
    from carlatune import apply

    where = addressing.given(**flags)
    plan = (apply.plan_undo(run_dir, address=where) if undo
            else apply.plan_apply(run_dir, force=force, address=where))
    driver = plan.resumed.driver
    # the machine's lock before its first read, held until the values are in (or back)
    with plan.resumed.machine_lock(), plan.run, driver:
        before = apply.held(plan)
        _show(plan, apply.rows(plan, before), undo)
        _confirm(plan, yes, undo)
        result = apply.undo(plan, before) if undo else apply.apply(plan, before)
    what = "put back the values from before the last apply" if undo else \
        "applied the recommended values"
    click.echo(f"{what}: {len(plan.targets)} channels written through the "
               f"{driver.kind or plan.resumed.profile.driver_kind} driver")
    if result.verified:
        click.echo(f"  read back: {', '.join(result.verified)}")
    if result.unverified:
        click.echo(f"  sent, not read back: {', '.join(result.unverified)} (the medium "
                   "cannot tell)")
    if not undo:
        click.echo(f"carlatune apply --undo {run_dir} puts back what they replaced")


def _show(plan: Plan, rows: list[Row], undo: bool) -> None:
    err = sys.stderr
    p = plan.resumed.profile
    driver = plan.resumed.driver
    kind = driver.kind or p.driver_kind  # a field-bus profile's dry run: its sim plant
    where = driver.address() or kind
    if plan.dry_run:
        click.echo(f"dry run {plan.run.path}: writing to the run's simulated plant (a fresh "
                   "one, gone when this command ends); nothing reaches a real machine",
                   file=err)
    click.echo(f"profile {p.name}: putting back the values from before the last apply"
               if undo else f"profile {p.name}: the gains file recommends "
               f"{plan.recommendation}", file=err)
    click.echo(f"writes through the {kind} driver ({where}):", file=err)
    for r in rows:
        now = "(not readable)" if r.current is None else f"{r.current:g}"
        click.echo(f"  {r.channel}: {now} -> {r.new:g} {r.unit}".rstrip()
                   + f" (limits {r.low:g}..{r.high:g})", file=err)
    if not undo:
        click.echo(f"what they hold now is journaled first ({plan.journal_path.name}) for "
                   "apply --undo", file=err)


def _confirm(plan: Plan, yes: bool, undo: bool) -> None:
    if yes or plan.dry_run:
        return
    confirm_write("put these values back into the machine?" if undo
                  else "write these values into the machine?")
