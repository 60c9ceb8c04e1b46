"""``identify``: click glue over :mod:`carlatune.experiment`."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from carlatune import session
from carlatune.commands import addressing
from carlatune.commands.confirm import confirm_write
from carlatune.signals import interrupting

if TYPE_CHECKING:
    from carlatune.experiment import Outcome, Plan

KINDS = ("fopdt", "sopdt", "integrating")


@click.command("identify")
@click.argument("profile")
@click.option("--dry-run", "dry", is_flag=True,
              help="Against the profile's simulated plant (or --model), in simulated time.")
@click.option("--model", metavar="SPEC", default=None,
              help="With --dry-run: simulate this process model under the profile's "
                   "channels (as dry-run --model).")
@click.option("--step", type=float, default=None,
              help="Step the set-point by this much from what the drive holds (default: "
                   "to the value of the profile's first excitation step).")
@click.option("--bump", is_flag=True,
              help="An output bump in manual mode instead of the set-point step, as the "
                   "profile's identify.bump names it (its mode and output channels read "
                   "first and put back).")
@click.option("--duration", type=float, default=None,
              help="Seconds recorded (default: the profile's trial.duration).")
@click.option("--kind", "kinds", type=click.Choice(KINDS), multiple=True,
              help="The models to fit (repeatable; default all three, the least BIC "
                   "chosen).")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed of a simulated plant (default: the profile's).")
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="The experiment's folder (model.yaml inside; default "
                   "runs/<profile>-identify-<time>), or FILE.yaml for the model file "
                   "(the folder then at its default).")
@click.option("--yes", "-y", is_flag=True, help="Do not ask before the first write.")
@click.option("--json", "as_json", is_flag=True, help="Print a final JSON object on stdout.")
@addressing.options
def identify(profile: str, dry: bool, model: str | None, step: float | None, bump: bool,
             duration: float | None, kinds: tuple[str, ...], seed: int | None,
             out: Path | None, yes: bool, as_json: bool, **flags: Any) -> None:
    """Identify PROFILE's loop: one set-point step on the drive's own gains (or, --bump,
    an output bump in manual mode), recorded; a FOPDT, SOPDT or integrating model fitted
    to pv on u; the model file, and the gains of the SIMC, lambda and AMIGO rules with
    their predicted reward. Shows what will be written where and asks first."""
    from carlatune.errors import UsageError
    from carlatune.experiment import execute, plan

    if model is not None and not dry:
        raise UsageError("--model: only a dry run (--dry-run) simulates a process model")
    p = plan(profile, mode=session.DRY_RUN if dry else session.RUN, seed=seed, out=out,
             model=model, address=addressing.given(**flags), step=step, duration=duration,
             kinds=kinds, bump=bump)
    # a machine another run holds is refused before the question, not after the answer
    with p.machine_lock():
        if not dry:
            _confirm(p, yes)
        with interrupting():
            outcome = execute(p)
    if as_json:
        click.echo(json.dumps(_as_dict(outcome)))
    else:
        _print(outcome, p, profile)


def _confirm(p: Plan, yes: bool) -> None:
    from carlatune.restore import profile_values, written_channels

    err = sys.stderr
    prof, trial = p.profile, p.profile.trial
    shape = p.shape()
    click.echo(f"identify {prof.name}: one experiment through the {prof.driver_kind} driver "
               f"({p.driver.address() or 'as configured'})", file=err)
    click.echo("  the gains: as the drive holds them (read first, written back unchanged)",
               file=err)
    click.echo(f"  after {trial.settle:g} s, recorded for {p.duration:g} s at "
               f"{trial.sample_rate:g} samples/s", file=err)
    if p.bump is not None:
        b = p.bump
        click.echo(f"  at 0 s: {b.output} = the output the drive holds ({p.u}), then "
                   f"{b.mode} = {b.manual:g} (manual)", file=err)
    click.echo(f"  at {p.at:g} s: {p.step_text()}, held to the end", file=err)
    click.echo("put back on every way out, at the values they hold when it starts:", file=err)
    fallback = profile_values(shape)
    for channel in written_channels(shape):
        how = ("read from the machine first" if p.driver.reads_back(channel)
               else f"not readable: put back at {fallback[channel]:g}")
        click.echo(f"  {channel}: {how}", file=err)
    if not yes:
        confirm_write("write to the machine and run the experiment?")


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _print(o: Outcome, p: Plan, given: str) -> None:
    from carlatune.identify.predict import best_rule
    from carlatune.identify.record import step_size
    from carlatune.restore import put_back_text

    assert o.identification is not None and o.model is not None
    fit = o.identification.best
    where = "dry run on a simulated plant" if p.mode == session.DRY_RUN else "on the machine"
    click.echo(f"identified {p.profile.name}: {fit.kind} (least BIC of "
               f"{', '.join(o.identification.fits)}), {where}")
    for name, value in fit.process.items():
        unit = "" if name == "K" else " s"
        click.echo(f"  {name:<2} = {_fmt(value)}{unit} +/- {fit.errors[name]:.2g}")
    of = (f"the {_fmt(abs(o.record.step))} step" if o.record.step
          else f"pv's {_fmt(step_size(o.record))} response to the bump")
    click.echo(f"  fit: RMS error {fit.rms:.3g} ({100 * fit.fraction:.2g} % of {of}), "
               f"{fit.samples} samples; noise {fit.noise:.3g}")
    click.echo("rules (the profile's parameters; predicted reward of one trial on the "
               "model):")
    for r in o.rules:
        values = "  ".join(f"{k} {_fmt(v)}" for k, v in r.candidate.items())
        pred = r.prediction
        predicted = ("n/a" if pred is None or pred.reward is None
                     else _fmt(pred.reward)) if pred is None or pred.status == "ok" \
            else f"{pred.status}: {pred.error}"
        clipped = "".join(f"; {n} clipped {_fmt(a)} -> {_fmt(b)}"
                          for n, (a, b) in r.clipped.items())
        click.echo(f"  {r.rule:<10} {values}   predicted {predicted}{clipped}")
    try:
        click.echo(f"  best predicted: {best_rule(o.rules).rule}")
    except ValueError as err:
        click.echo(f"  {err}")
    click.echo(f"values from before the experiment put back: {put_back_text(o.unverified)}")
    click.echo(f"model file: {o.model_path}")
    click.echo(f"rehearse: carlatune dry-run {given} --model {o.model_path}")


def _as_dict(o: Outcome) -> dict[str, Any]:
    from carlatune.identify.predict import best_rule

    assert o.identification is not None and o.model is not None
    fit = o.identification.best

    def finite(x: float | None) -> float | None:
        return x if x is not None and math.isfinite(x) else None

    try:
        best: str | None = best_rule(o.rules).rule
    except ValueError:
        best = None
    return {"run_dir": str(o.run_path), "model_file": str(o.model_path), "kind": fit.kind,
            "parameters": fit.process, "errors": {k: finite(fit.errors[k]) for k in
                                                  fit.process},
            "rms": fit.rms, "error_of_step": fit.fraction, "noise": fit.noise,
            "step": o.record.step, "held": o.held,
            "fits": {k: {"parameters": f.process, "bic": f.bic, "rms": f.rms}
                     for k, f in o.identification.fits.items()},
            "rules": {r.rule: {"values": r.candidate,
                               "clipped": {n: list(v) for n, v in r.clipped.items()},
                               "predicted": None if r.prediction is None
                               else r.prediction.reward} for r in o.rules},
            "best_rule": best, "restored": o.restored, "unverified": o.unverified}
