"""``carlatune profiles list | show NAME | validate FILE``."""

from __future__ import annotations

import click

from carlatune.profile import builtin_names, load_profile
from carlatune.profile.load import resolve


@click.group("profiles")
def profiles() -> None:
    """The built-in machine profiles, and checks of your own."""


@profiles.command("list")
def list_profiles() -> None:
    """Built-in profiles, one a line: name, machine, driver, description."""
    for name in builtin_names():
        p = load_profile(name)
        click.echo(f"{name:<28} {p.driver_kind:<7} {p.description}")


@profiles.command("show")
@click.argument("name")
def show(name: str) -> None:
    """Print a profile's text (a built-in name or a file)."""
    click.echo(resolve(name).read_text(), nl=False)


@profiles.command("validate")
@click.argument("files", nargs=-1, required=True)
def validate(files: tuple[str, ...]) -> None:
    """Check profiles without touching any machine: schema, then driver, channels and
    learner as a dry run would build them. Exit 2 at the first bad one."""
    from carlatune import session

    for f in files:
        # building the run's driver only reads its settings (register map, DBC file):
        # nothing is opened, so validation is safe next to a running machine
        plan = session.plan(f, mode=session.RUN)
        click.echo(f"{f}: ok ({plan.profile.name}: {len(plan.profile.parameters)} "
                   f"parameter(s), driver {plan.profile.driver_kind})")


@profiles.command("derivations")
def derivations() -> None:
    """Derivations a profile's `derived:` section can use, with what they compute."""
    from carlatune.derived import DERIVATIONS, derivation

    for name in sorted(DERIVATIONS):
        first = (derivation(name).__doc__ or "").strip().split("\n\n")[0]
        click.echo(f"{name:<24} {' '.join(first.split())}")
