"""``carlatune profiles list | show NAME | validate FILE``."""

from __future__ import annotations

import json

import click

from carlatune.profile import builtin_names, load_profile
from carlatune.profile.load import resolve


@click.group("profiles")
def profiles() -> None:
    """The built-in machine profiles, and checks of your own."""


@profiles.command("list")
@click.option("--json", "as_json", is_flag=True,
              help="A JSON list instead: name, machine, driver, learner, trials, parameters "
                   "(with units and bounds), description.")
def list_profiles(as_json: bool) -> None:
    """Built-in profiles, one a line: name, driver, description."""
    loaded = {name: load_profile(name) for name in builtin_names()}
    if as_json:
        click.echo(json.dumps([{
            "name": name, "machine": p.machine, "driver": p.driver_kind,
            "learner": p.learner.type, "trials": p.stop.trials,
            "parameters": {n: {"low": q.low, "high": q.high, "baseline": q.baseline,
                               "unit": q.unit} for n, q in p.parameters.items()},
            "description": p.description} for name, p in loaded.items()], indent=1))
        return
    for name, p in loaded.items():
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
    from carlatune.plaintext import summary

    for name in sorted(DERIVATIONS):
        click.echo(f"{name:<24} {summary(derivation(name).__doc__)}")
