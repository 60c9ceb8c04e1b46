"""A run given ``--start`` measures the start values in a trial of their own, right after
the baseline, and never ends recommending values that measured worse than them or the
baseline: the verified values only if they beat both, else the better of the two."""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from carlatune.cli import main
from carlatune.errors import UsageError
from carlatune.journal import read_journal, read_run_journal
from carlatune.recommendation import BASELINE, START, TUNED, choose
from tests.toys import LAG_PROFILE

#: the toy lag's gain bound
KP_HIGH = 20.0
#: the toy lag scored by the level it settles at, kp / (1 + kp) under its P control and
#: without noise: it rises with kp, so kp at its bound is the optimum and no other value
#: scores as well (the last reading, settled, does not depend on the trial before, as the
#: IAE's first reading, taken before the start edge resets the lag, does)
LEVEL_PROFILE = LAG_PROFILE.replace(
    "    - {metric: iae, signal: y, setpoint: 1.0, weight: -1.0}\n",
    "    - {metric: final, signal: y, weight: 1.0}\n")


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def start_file(tmp_path: Path, kp: float) -> Path:
    """A gains file whose values start the search (``--start``)."""
    path = tmp_path / f"start-{kp:g}.yaml"
    path.write_text(yaml.safe_dump({"parameters": {"kp": {"value": kp}}}))
    return path


def dry_run(profile: Path, out: Path, *args: str) -> str:
    code, text, err = invoke("dry-run", str(profile), "--out", str(out), "-q", *args)
    assert code == 0, err
    return text


def kinds(run: Path) -> list[str]:
    return [r["kind"] for r in read_journal(run / "journal.jsonl")]


def trial(run: Path, kind: str) -> dict[str, Any]:
    return next(r for r in read_journal(run / "journal.jsonl") if r["kind"] == kind)


def gains(run: Path) -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((run / "gains.yaml").read_text())
    return data


def strip(run: Path) -> list[dict[str, Any]]:
    """The journal without its times."""
    return [{k: v for k, v in r.to_json().items() if k not in ("started", "ended")}
            for r in read_run_journal(run / "journal.jsonl", started=True)]


@pytest.fixture(scope="module")
def at_the_optimum(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dry run of the toy lag scored by its level, started at its optimum: its
    verification trial cannot beat the start."""
    folder = tmp_path_factory.mktemp("optimum")
    profile = folder / "lag.yaml"
    assert LEVEL_PROFILE != LAG_PROFILE
    profile.write_text(LEVEL_PROFILE)
    run = folder / "run"
    out = dry_run(profile, run, "--trials", "2", "--start", str(start_file(folder, KP_HIGH)))
    (folder / "out.txt").write_text(out)
    return run


def test_a_start_the_search_does_not_beat_is_measured_and_recommended(
        at_the_optimum: Path) -> None:
    run = at_the_optimum
    assert kinds(run) == ["before", "baseline", "start", "learn", "learn", "verify",
                          "restore"]
    start, base, verify = trial(run, "start"), trial(run, "baseline"), trial(run, "verify")
    assert (start["index"], start["trial"], start["status"]) == (1, 0, "ok")
    assert start["candidate"] == start["written"] == {"kp": KP_HIGH}
    assert base["candidate"] == {"kp": 1.0}
    # the learner was told its own trials only: the checkpoint counts two
    assert json.loads((run / "checkpoint.json").read_text())["told"] == 2
    assert verify["measured_reward"] <= start["measured_reward"]
    data = gains(run)
    assert data["run"]["recommends"] == "start"
    assert data["run"]["recommendation"] == (
        f"start (the verification trial scored {verify['measured_reward']:.6g}, the "
        f"baseline {base['measured_reward']:.6g}, the start {start['measured_reward']:.6g})")
    kp = data["parameters"]["kp"]
    assert kp["value"] == kp["start"] == KP_HIGH
    assert kp["tuned"] == verify["candidate"]["kp"] and kp["baseline"] == 1.0
    assert data["measured"]["start"]["reward"] == start["measured_reward"]
    assert {c: w["value"] for c, w in data["writes"].items()} == {"kp": KP_HIGH}
    out = (run.parent / "out.txt").read_text()
    assert f"kp = {verify['candidate']['kp']:.6g} 1   (start 20, baseline 1)" in out
    assert (f"reward: tuned {verify['measured_reward']:.6g}, start "
            f"{start['measured_reward']:.6g}, baseline {base['measured_reward']:.6g}") in out
    assert "the tuned values did not beat the start" in out
    assert "the gains file recommends the start values" in out


def test_every_export_form_says_start(at_the_optimum: Path) -> None:
    forms = {fmt: invoke("export", str(at_the_optimum), "--format", fmt)
             for fmt in ("yaml", "json", "csv", "st")}
    assert all(code == 0 for code, _, _ in forms.values()), forms
    assert "# recommends start (the verification trial scored " in forms["yaml"][1]
    assert yaml.safe_load(forms["yaml"][1])["parameters"]["kp"]["value"] == KP_HIGH
    data = json.loads(forms["json"][1])
    assert data["run"]["recommends"] == "start"
    assert data["parameters"]["kp"]["value"] == KP_HIGH
    rows = list(csv.DictReader(io.StringIO(forms["csv"][1])))
    assert {(r["row"], r["parameter"], float(r["value"]), r["recommends"]) for r in rows} == {
        ("parameter", "kp", KP_HIGH, "start"), ("write", "kp", KP_HIGH, "start")}
    text = forms["st"][1]
    assert "(* recommends start (the verification trial scored " in text
    assert "TOY_LAG_KP : LREAL := 20.0;" in text


def test_apply_writes_the_start_values(at_the_optimum: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(at_the_optimum, run)
    code, _, err = invoke("apply", str(run), "--yes")
    assert code == 0, err  # measured on their own and better than both: no --force
    assert "the gains file recommends start (" in err
    lines = read_journal(run / "apply.jsonl")
    assert lines[0]["writing"] == {"kp": KP_HIGH}
    assert lines[-1]["kind"] == "apply" and lines[-1]["status"] == "ok"


def test_the_json_summary_and_the_report_show_the_start(at_the_optimum: Path,
                                                        tmp_path: Path) -> None:
    profile = tmp_path / "level.yaml"
    profile.write_text(LEVEL_PROFILE)
    code, text, err = invoke("dry-run", str(profile), "--trials", "2", "-q", "--json",
                             "--start", str(start_file(tmp_path, KP_HIGH)), "--out",
                             str(tmp_path / "json"))
    assert code == 0, err
    summary = json.loads(text)
    assert summary["recommends"] == "start" and summary["recommended"] == {"kp": KP_HIGH}
    assert summary["start_status"] == "ok"
    assert summary["start_reward"] == trial(tmp_path / "json", "start")["measured_reward"]
    pytest.importorskip("matplotlib")
    from carlatune.report import load_run, response_trials

    data = load_run(at_the_optimum)
    assert [label for label, _ in response_trials(data)] == [
        "baseline", "start (recommended)", "verification"]
    code, _, err = invoke("report", str(at_the_optimum), "--output",
                          str(tmp_path / "report"))
    assert code == 0, err
    page = (tmp_path / "report" / "report.html").read_text()
    assert "<td>start (--start) (recommended)</td><td>0</td>" in page
    assert "<td>recommends</td><td>start (the verification trial scored " in page


@pytest.mark.parametrize("kept", [2, 4], ids=["killed-before-the-start", "killed-after-it"])
def test_resume_runs_the_start_trial_once(at_the_optimum: Path, tmp_path: Path,
                                         kept: int) -> None:
    """Killed after the baseline trial's line (no start line) the resume runs the start
    trial; killed after the start trial's it does not run it again. No checkpoint, no gains
    file either way; the resumed run is the uninterrupted one."""
    run = tmp_path / "run"
    shutil.copytree(at_the_optimum, run)
    journal = run / "journal.jsonl"
    journal.write_text("".join(journal.read_text().splitlines(keepends=True)[:kept]))
    for name in ("checkpoint.json", "gains.yaml"):
        (run / name).unlink()
    code, _, err = invoke("resume", str(run), "--quiet")
    assert code == 0, err
    assert kinds(run).count("start") == 1 and kinds(run).count("baseline") == 1
    assert strip(run) == strip(at_the_optimum)
    assert gains(run)["run"]["recommends"] == "start"


def _with_line(run: Path, at: int, line: dict[str, Any]) -> Path:
    """The run's journal with ``line`` inserted at ``at`` (0-based), the trials after it
    renumbered as if the tuner had written it."""
    lines = read_journal(run / "journal.jsonl")
    lines.insert(at, line)
    index = 0
    for rec in lines:
        if rec["kind"] not in ("before", "restore"):
            rec["index"] = index
            index += 1
    (run / "journal.jsonl").write_text("".join(json.dumps(r, sort_keys=True) + "\n"
                                               for r in lines))
    return run / "journal.jsonl"


def test_a_start_line_in_a_run_given_no_start_is_refused(lag_profile: Path,
                                                         tmp_path: Path) -> None:
    run = tmp_path / "run"
    dry_run(lag_profile, run, "--trials", "2")
    assert "start" not in kinds(run)
    start = {**trial(run, "baseline"), "kind": "start"}
    journal = _with_line(run, 2, start)
    for command in ("export", "resume", "report"):
        code, out, err = invoke(command, str(run))
        assert code == 2 and out == "", (command, err)
        assert err == (f"carlatune: error: {journal}:3: journal out of sequence: a start "
                       "trial in a run given no start (meta.json has no 'start') (a line "
                       "deleted, repeated or moved?); the journal is the run's record and is "
                       "not carried on without it\n")


@pytest.mark.parametrize(("at", "line", "what"), [
    (3, "start", "a start trial not right after the baseline trial"),   # repeated
    (4, "start", "a start trial not right after the baseline trial"),   # after a trial
    (2, "baseline", "a baseline trial after the first trial"),          # before the start
])
def test_a_start_line_elsewhere_is_refused(at_the_optimum: Path, tmp_path: Path, at: int,
                                           line: str, what: str) -> None:
    run = tmp_path / "run"
    shutil.copytree(at_the_optimum, run)
    journal = _with_line(run, at, dict(trial(run, line)))
    with pytest.raises(UsageError, match=rf"^{journal}:{at + 1}: journal out of sequence: "
                                         rf"{what} "):
        read_run_journal(journal, started=True)


def test_a_start_trial_numbered_other_than_0_is_refused(at_the_optimum: Path,
                                                        tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(at_the_optimum, run)
    lines = read_journal(run / "journal.jsonl")
    lines[2]["trial"] = 1
    (run / "journal.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    with pytest.raises(UsageError, match=r":3: journal out of sequence: a start trial "
                                         r"numbered 1, not 0 "):
        read_run_journal(run / "journal.jsonl", started=True)


def test_a_start_that_fails_is_said_and_the_run_goes_on(tmp_path: Path) -> None:
    """The toy lag's reading is lost above 0.93, which kp 20 reaches (its level is
    kp / (1 + kp)) and the baseline's kp 1 does not: the start trial fails, and so do the
    learner's first draws around it (the failures in a row a run stands raised)."""
    profile = tmp_path / "lag.yaml"
    profile.write_text(LAG_PROFILE.replace("    plant: toy-lag\n", "    plant: toy-lag\n"
                                           "    options: {fail_above: 0.93}\n")
                       + "safety:\n  max_failures: 10\n")
    run = tmp_path / "run"
    out = dry_run(profile, run, "--trials", "3", "--start", str(start_file(tmp_path,
                                                                            KP_HIGH)))
    start = trial(run, "start")
    assert start["status"] == "failed" and start["measured_reward"] is None
    assert kinds(run)[-1] == "restore" and "verify" in kinds(run)
    assert "the start trial failed: " in out and "its values are not recommended" in out
    data = gains(run)
    assert data["run"]["recommends"] in (TUNED, BASELINE)
    assert "the start no reward (the trial did not complete)" in data["run"]["recommendation"]
    assert data["measured"]["start"]["status"] == "failed"


@pytest.mark.parametrize(("kp", "seed"), [(0.5, 1), (3.0, 2), (8.0, 3), (KP_HIGH, 4)])
def test_the_recommended_values_measured_the_best_of_the_three(lag_profile: Path,
                                                               tmp_path: Path, kp: float,
                                                               seed: int) -> None:
    run = tmp_path / "run"
    dry_run(lag_profile, run, "--trials", "3", "--seed", str(seed), "--start",
            str(start_file(tmp_path, kp)))
    measured = {kind: trial(run, kind) for kind in ("baseline", "start", "verify")}
    best = max(r["measured_reward"] for r in measured.values())
    data = gains(run)
    chosen = measured[{TUNED: "verify", START: "start", BASELINE: "baseline"}[
        data["run"]["recommends"]]]
    assert chosen["measured_reward"] == best
    assert {n: p["value"] for n, p in data["parameters"].items()} == chosen["candidate"]


REWARDS = st.none() | st.floats(-1e6, 1e6, allow_nan=False)


@given(tuned=REWARDS, baseline=REWARDS, start=REWARDS, started=st.booleans())
def test_the_choice_is_the_best_measured_of_the_three(tuned: float | None,
                                                      baseline: float | None,
                                                      start: float | None,
                                                      started: bool) -> None:
    choice = choose(tuned, baseline, start, verified=True, started=started)
    rewards = {TUNED: tuned, BASELINE: baseline, **({START: start} if started else {})}
    measured = [r for r in rewards.values() if r is not None]
    assert choice.reward == (max(measured) if measured else None)
    assert choice.reward == rewards[choice.recommends]
    # the tuned values only when they beat every other measured trial
    others = [r for k, r in rewards.items() if k != TUNED and r is not None]
    assert (choice.recommends == TUNED) == (not others or (tuned is not None
                                                            and tuned > max(others)))


def test_an_unverified_run_recommends_the_learner_whatever_was_measured() -> None:
    choice = choose(None, -1.0, -0.5, verified=False, started=True)
    assert (choice.recommends, choice.reward) == (TUNED, None)
    assert choice.text == "tuned (the learner's recommendation, not verified)"


@pytest.mark.parametrize("on_abort", ["continue", "stop"])
def test_a_start_that_aborts_goes_on_unless_the_profile_stops_on_an_abort(
        tmp_path: Path, on_abort: str) -> None:
    """kp 20 takes the toy lag's level past an envelope at 0.93 that the baseline's kp 1
    stays inside: the start trial aborts."""
    profile = tmp_path / "lag.yaml"
    profile.write_text(LAG_PROFILE.replace("  y: {}\n", "  y: {high: 0.93}\n")
                       + f"safety:\n  on_abort: {on_abort}\n")
    run = tmp_path / "run"
    code, out, err = invoke("dry-run", str(profile), "--out", str(run), "-q", "--trials", "2",
                            "--start", str(start_file(tmp_path, KP_HIGH)))
    assert trial(run, "start")["status"] == "aborted"
    assert kinds(run)[-1] == "restore"
    if on_abort == "stop":
        assert code == 5, err
        assert "carlatune: error: the start trial aborted: " in err
        assert "learn" not in kinds(run)
    else:
        assert code == 0, err
        assert "the start trial aborted: " in out and "verify" in kinds(run)
        assert gains(run)["run"]["recommends"] != START
