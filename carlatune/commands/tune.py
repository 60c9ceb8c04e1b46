"""``dry-run``, ``run`` and ``resume``: click glue over :mod:`carlatune.session`."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from carlatune import session
from carlatune.commands import addressing
from carlatune.commands.confirm import confirm_write
from carlatune.errors import SafetyStop
from carlatune.profile.model import Profile
from carlatune.progress import Progress
from carlatune.signals import interrupting

if TYPE_CHECKING:
    from carlatune.tuner import Summary


def _options(f: Callable[..., Any]) -> Callable[..., Any]:
    for option in reversed([
        click.option("--trials", type=click.IntRange(min=1), default=None,
                     help="Learning trials (default: the profile's stop.trials)."),
        click.option("--seed", type=click.IntRange(min=0), default=None,
                     help="Seed of the learner and plant (default: the profile's)."),
        click.option("--out", type=click.Path(path_type=Path), default=None,
                     help="Run directory (default: runs/<profile>-<time>)."),
        click.option("--baseline", "baseline_file", type=click.Path(path_type=Path,
                     dir_okay=False), default=None,
                     help="Start from the values of a gains file (a yaml export)."),
        click.option("--start", "start_file", type=click.Path(path_type=Path,
                     dir_okay=False), default=None,
                     help="Start the search from a model file's rule gains (carlatune "
                          "identify) or a gains file's values, measured in a trial of "
                          "their own after the baseline's and recommended if the search "
                          "does not beat them."),
        click.option("--start-rule", type=click.Choice(START_RULES), default=None,
                     help="With a model file: the rule whose gains start the search "
                          "(default: the best predicted)."),
        click.option("--json", "as_json", is_flag=True,
                     help="Print a final JSON object on stdout."),
        click.option("--quiet", "-q", is_flag=True, help="No progress line."),
    ]):
        f = option(f)
    return f


#: the rules --start-rule names (carlatune.identify.rules.FAMILIES)
START_RULES = ("simc", "lambda", "amigo", "amigo-pi", "amigo-pid")


def _start_from(path: Path | None, rule: str | None) -> Callable[[Any], Any] | None:
    if path is None:
        if rule is not None:
            from carlatune.errors import UsageError

            raise UsageError(f"--start-rule {rule}: give the model file with --start")
        return None
    from carlatune.identify.start import start_from

    return lambda profile: start_from(path, profile, rule)


def _baseline_from(path: Path | None) -> Callable[[Any], Any] | None:
    if path is None:
        return None
    from carlatune.export import read_baseline

    return lambda profile: read_baseline(path, profile)


def _finish(summary: Summary, plan: session.Plan, as_json: bool) -> None:
    if as_json:
        click.echo(json.dumps(summary.as_dict()))
        return
    p = plan.profile
    where = ("dry run on a simulated plant" if plan.mode == session.DRY_RUN
             else f"on {_target(plan)}")
    click.echo(f"tuned {p.name} in {summary.trials} trials ({summary.failed} failed), "
               f"{where}; stopped by {summary.stopped_by}")
    start = summary.start
    for name, value in summary.best.items():
        param = p.parameters[name]
        beside = f"start {start[name]:.6g}, " if start is not None else ""
        click.echo(f"  {name} = {value:.6g} {param.unit}".rstrip()
                   + f"   ({beside}baseline {param.baseline:.6g})")

    def fmt(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.6g}"

    started = summary.start_status is not None
    click.echo(f"reward: tuned {fmt(summary.best_reward)}, "
               + (f"start {fmt(summary.start_reward)}, " if started else "")
               + f"baseline {fmt(summary.baseline_reward)}")
    if started and summary.start_status != "ok":
        click.echo(f"the start trial {summary.start_status}: {summary.start_error}; its "
                   "values are not recommended")
    recommends = summary.recommends
    if summary.verified and recommends == "baseline":
        rivals = " or the start" if started else ""
        click.echo(f"the tuned values did not beat the baseline{rivals} "
                   f"({fmt(summary.best_reward)} vs {fmt(summary.baseline_reward)}): the "
                   "gains file recommends the baseline")
    elif recommends == "start":
        click.echo(f"the tuned values did not beat the start ({fmt(summary.best_reward)} vs "
                   f"{fmt(summary.start_reward)}): the gains file recommends the start "
                   "values")
    click.echo(f"values from before the run put back: {_restored(summary)}")
    click.echo(f"gains file: {Path(summary.run_dir) / 'gains.yaml'}")


def _restored(summary: Summary) -> str:
    from carlatune.restore import put_back_text

    if not summary.restored:
        return f"NO: not put back: {', '.join(summary.not_put_back)}"
    return put_back_text(summary.unverified)


def _run(plan: session.Plan, quiet: bool, as_json: bool, resume: bool = False) -> None:
    progress = Progress(plan.trials, enabled=False if quiet else None)
    try:
        # every terminating signal unwinds the run through its restore; the CLI's boundary
        # prints the last line of an interrupted run (carlatune.cli)
        with interrupting():
            if resume:
                summary = session.execute_resume(plan, progress)
            else:
                summary = session.execute(plan, progress)
    finally:
        progress.close()
    _finish(summary, plan, as_json)
    if not summary.restored:
        raise SafetyStop(summary.restore_failure or "the values from before the run could "
                         "not be put back: check the machine's settings now")


@click.command("dry-run")
@click.argument("profile")
@_options
@click.option("--model", metavar="SPEC", default=None,
              help="Simulate this process model under the profile's own channels instead "
                   "of its machine: fopdt:K=2,T=5,L=0.5, sopdt:K=2,T1=5,T2=1,L=0.5, "
                   "integrating:K=0.1,L=1, or a model file (docs/profiles.md).")
def dry_run(profile: str, trials: int | None, seed: int | None, out: Path | None,
            baseline_file: Path | None, start_file: Path | None, start_rule: str | None,
            as_json: bool, quiet: bool, model: str | None) -> None:
    """Tune PROFILE (a built-in name or a file) against its simulated plant, in simulated
    time. Never opens a real bus."""
    plan = session.plan(profile, mode=session.DRY_RUN, trials=trials, seed=seed, out=out,
                        baseline_from=_baseline_from(baseline_file), model=model,
                        start_from=_start_from(start_file, start_rule))
    _started(plan)
    _run(plan, quiet, as_json)


@click.command("run")
@click.argument("profile")
@_options
@click.option("--yes", "-y", is_flag=True, help="Do not ask before the first write.")
@addressing.options
def run(profile: str, trials: int | None, seed: int | None, out: Path | None,
        baseline_file: Path | None, start_file: Path | None, start_rule: str | None,
        as_json: bool, quiet: bool, yes: bool, **flags: Any) -> None:
    """Tune PROFILE on the real machine. Shows what will be written where and asks first.
    The address flags override the profile's driver section."""
    plan = session.plan(profile, mode=session.RUN, trials=trials, seed=seed, out=out,
                        baseline_from=_baseline_from(baseline_file),
                        address=addressing.given(**flags),
                        start_from=_start_from(start_file, start_rule))
    _started(plan)
    # a machine another run holds is refused before the question, not after the answer
    with plan.machine_lock():
        _confirm(plan, yes)
        _run(plan, quiet, as_json)


def _started(plan: session.Plan) -> None:
    """Where the search starts, when --start moved it (on stderr, before anything runs)."""
    start = plan.meta.get("start")
    if not start:
        return
    values = ", ".join(f"{n} = {v:.4g}" for n, v in start["values"].items())
    what = (f"the {start['rule']} rule's gains for the model in {start['file']} (predicted "
            f"reward {start['predicted']:.4g})" if "rule" in start
            else f"the values of {start['file']}")
    clipped = "".join(f"; {n} clipped from {a:.4g} to {b:.4g}"
                      for n, (a, b) in start.get("clipped", {}).items())
    click.echo(f"the search starts from {what}: {values}{clipped}", file=sys.stderr)


def _confirm(plan: session.Plan, yes: bool) -> None:
    from carlatune.restore import profile_values, written_channels

    p = plan.profile
    err = sys.stderr
    trials = (f"{plan.trials} trials" if plan.done is None else f"{plan.done} of {plan.trials} "
              f"trials done, {max(plan.trials - plan.done, 0)} to go,")
    click.echo(f"profile {p.name}: {trials} through the {p.driver_kind} driver "
               f"({plan.driver.address() or _where(p.driver_config)})", file=err)
    click.echo("writes, within these limits (the baseline first):", file=err)
    for param in p.parameters.values():
        target = param.write or "(derived only)"
        click.echo(f"  {param.name} -> {target}: {param.low:g}..{param.high:g} {param.unit}"
                   f" (baseline {param.baseline:g})", file=err)
    for d in p.derived.values():
        click.echo(f"  {d.name} ({d.using}) -> {', '.join(d.writes.values())}", file=err)
    for x in p.trial.excitation:
        click.echo(f"  at {x.at:g} s of each trial: "
                   + ", ".join(f"{c} = {v:g}" for c, v in x.write.items()), file=err)
    if p.safety.abort_writes:
        click.echo("  after an aborted trial: " + ", ".join(
            f"{c} = {v:g}" for c, v in p.safety.abort_writes.items()), file=err)
    if p.trial.start is not None:
        click.echo(f"  trial start edge -> {p.trial.start}", file=err)
    if p.safety.owner is not None:
        click.echo(f"  a random ownership token -> {p.safety.owner}, read back before each "
                   "trial (safety.owner)", file=err)
    click.echo("put back on every way out, at the values they hold when the run starts:",
               file=err)
    fallback = profile_values(p)
    for channel, where in written_channels(p).items():
        how = ("read from the machine first" if plan.driver.reads_back(channel)
               else f"not readable: put back at {fallback[channel]:g} "
                    f"({_said_by(p, channel, where)})")
        click.echo(f"  {channel}: {how}", file=err)
    if yes:
        return
    confirm_write(f"write to {_target(plan)} and start tuning?")


def _target(plan: session.Plan) -> str:
    """What a run writes to: ``run`` of a profile whose driver is a simulator (``driver:
    {sim: ...}``) drives a simulated plant, not a machine, and says so."""
    return "the simulated plant" if plan.profile.driver_kind == "sim" else "the machine"


def _said_by(profile: Profile, channel: str, where: str) -> str:
    """Where the value put back on a channel that cannot be read comes from (as
    :func:`carlatune.restore.profile_values` takes it)."""
    if where.startswith(("parameters.", "derived.")):
        return "the baseline"
    return "safety.restore" if channel in profile.safety.restore else "its low level"


def _where(config: Any) -> str:
    if isinstance(config, dict):
        for key in ("url", "channel", "plant"):
            if key in config:
                return f"{key} {config[key]}"
    return "as configured"


@click.command("resume")
@click.argument("run_dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print a final JSON object on stdout.")
@click.option("--quiet", "-q", is_flag=True, help="No progress line.")
@click.option("--yes", "-y", is_flag=True, help="Do not ask before writing (real machines).")
def resume(run_dir: Path, as_json: bool, quiet: bool, yes: bool) -> None:
    """Continue an interrupted run exactly where it stopped."""
    plan = session.plan_resume(run_dir)
    with plan.machine_lock():
        if plan.mode == session.RUN:
            _confirm(plan, yes)
        _run(plan, quiet, as_json, resume=True)
