"""``carlatune profiles list --json`` and ``profiles derivations`` in plain text."""

from __future__ import annotations

import json

from click.testing import CliRunner

from carlatune.cli import main
from carlatune.derived import DERIVATIONS, register_derivation
from carlatune.plaintext import plain, summary
from carlatune.profile import builtin_names, load_profile


def test_list_as_json_holds_every_builtin_profile() -> None:
    r = CliRunner().invoke(main, ["profiles", "list", "--json"])
    assert r.exit_code == 0, r.output
    listed = json.loads(r.stdout)
    assert [p["name"] for p in listed] == builtin_names()
    motor = next(p for p in listed if p["name"] == "linear-motor-modbus")
    profile = load_profile("linear-motor-modbus")
    assert motor["machine"] == profile.machine == "linear-motor"
    assert motor["driver"] == "modbus" and motor["learner"] == profile.learner.type
    assert motor["trials"] == profile.stop.trials
    assert motor["description"] == profile.description
    assert motor["parameters"] == {
        n: {"low": p.low, "high": p.high, "baseline": p.baseline, "unit": p.unit}
        for n, p in profile.parameters.items()}


def test_plain_drops_inline_markup() -> None:
    assert plain("The derivation ``tractor-slip-gains`` (registered in\n   "
                 ":mod:`carlatune.derived`)") == ("The derivation tractor-slip-gains "
                                                  "(registered in carlatune.derived)")
    assert plain(":func:`~carlatune.derived.derivation` and :py:class:`a Profile "
                 "<carlatune.profile.model.Profile>`; `x` * 2") == (
        "derivation and a Profile; x * 2")
    assert summary("First paragraph\n    goes on.\n\n    Second.") == "First paragraph goes on."
    assert summary(None) == ""


def _marked_up(parameters: object, options: object) -> dict[str, float]:
    """Writes ``ff`` from the :class:`~carlatune.profile.model.Parameter` ``kp`` (see
    :func:`carlatune.derived.derivation`).

    Not shown."""
    return {}


def test_derivations_are_listed_in_plain_text() -> None:
    register_derivation("test-marked-up", f"{__name__}:_marked_up")
    try:
        r = CliRunner().invoke(main, ["profiles", "derivations"])
    finally:
        del DERIVATIONS["test-marked-up"]
    assert r.exit_code == 0, r.output
    lines = dict(line.split(None, 1) for line in r.stdout.splitlines())
    assert lines["test-marked-up"] == ("Writes ff from the Parameter kp (see "
                                       "carlatune.derived.derivation).")
    assert lines["tractor-slip-gains"].startswith(
        "The derivation tractor-slip-gains: the eq 6.14 gains from the profile's slip parameter")
    assert not any(mark in r.stdout for mark in ("``", ":mod:", ":func:", "`"))
