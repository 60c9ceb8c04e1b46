from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.journal import read_journal
from tests.clihelp import carlatune, kill_when_held, popen, popen_held


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def test_dry_run_json_summary(lag_profile: Path, tmp_path: Path) -> None:
    code, out, err = invoke("dry-run", str(lag_profile), "--trials", "30", "--seed", "2",
                            "--out", str(tmp_path / "run"), "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert set(summary) >= {"run_dir", "trials", "best", "best_reward", "baseline_reward"}
    assert summary["trials"] == 30 and summary["run_dir"] == str(tmp_path / "run")
    assert 0.1 <= summary["best"]["kp"] <= 20.0
    # a P controller with larger gain tracks better: tuning beats kp = 1
    assert summary["best_reward"] > summary["baseline_reward"]
    assert (tmp_path / "run" / "gains.yaml").is_file()
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["seed"] == 2 and meta["mode"] == "dry-run"


def test_human_summary_names_the_gains_file(lag_profile: Path, tmp_path: Path) -> None:
    code, out, _ = invoke("dry-run", str(lag_profile), "--trials", "5", "--out",
                          str(tmp_path / "r"))
    assert code == 0
    assert "kp = " in out and f"gains file: {tmp_path / 'r' / 'gains.yaml'}" in out


def test_same_seed_same_journal(lag_profile: Path, tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert invoke("dry-run", str(lag_profile), "--trials", "12", "--out",
                      str(tmp_path / name), "--quiet")[0] == 0
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("started", "ended")}  # noqa: E731
                        for r in rs]
    a = strip(read_journal(tmp_path / "a" / "journal.jsonl"))
    assert a == strip(read_journal(tmp_path / "b" / "journal.jsonl"))


def test_broken_profile_is_one_line_and_exit_2(lag_profile: Path, tmp_path: Path) -> None:
    lag_profile.write_text(lag_profile.read_text().replace("sample_rate:", "sample_rat:"))
    r = carlatune("dry-run", str(lag_profile), "--out", str(tmp_path / "run"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "sample_rat: unknown key (did you mean 'sample_rate'?)" in r.stderr
    assert not (tmp_path / "run").exists()


def test_a_removed_learner_option_is_one_line_and_exit_2(lag_profile: Path,
                                                         tmp_path: Path) -> None:
    # `schedule: false` is now `spread_end` equal to `spread`: a profile that still sets
    # it is refused before anything is written, naming the option
    doc = yaml.safe_load(lag_profile.read_text())
    doc["learner"] = {"type": "carla-budget", "options": {"schedule": False}}
    lag_profile.write_text(yaml.safe_dump(doc))
    r = carlatune("dry-run", str(lag_profile), "--out", str(tmp_path / "run"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "learner: carla-budget: unknown option 'schedule'" in r.stderr
    assert "spread_end" in r.stderr  # among the known ones
    assert not (tmp_path / "run").exists()


def test_unknown_builtin_profile_suggests(tmp_path: Path) -> None:
    code, _, err = invoke("dry-run", "no-such-machine")
    assert code == 2 and "unknown profile 'no-such-machine'" in err


def test_run_refuses_without_confirmation(lag_profile: Path, tmp_path: Path) -> None:
    code, _, err = invoke("run", str(lag_profile), "--out", str(tmp_path / "run"))
    assert code == 2 and "without confirmation" in err
    assert not (tmp_path / "run").exists()


def test_run_shows_what_it_writes_then_tunes(lag_profile: Path, tmp_path: Path) -> None:
    code, out, err = invoke("run", str(lag_profile), "--yes", "--trials", "4", "--out",
                            str(tmp_path / "run"), "--json")
    assert code == 0, err
    assert "kp -> kp: 0.1..20" in err and "trial start edge -> start" in err
    # every channel it writes, the excitation's set-point too, and how each is put back
    assert "at 0 s of each trial: setpoint = 1" in err
    put_back = err[err.index("put back on every way out"):].splitlines()[1:]
    assert put_back == [f"  {c}: read from the machine first" for c in ("kp", "setpoint",
                                                                         "start")]
    assert json.loads(out)["trials"] == 4


def test_export_formats_and_baseline_round_trip(lag_profile: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert invoke("dry-run", str(lag_profile), "--trials", "10", "--out", str(run), "-q")[0] == 0
    code, text, _ = invoke("export", str(run))
    assert code == 0
    data = yaml.safe_load(text)
    kp = data["parameters"]["kp"]["value"]
    assert data["run"]["trials"] == 10 and data["profile"]["name"] == "toy-lag"
    assert data["measured"]["baseline"]["values"] == {"kp": 1.0}
    assert data["measured"]["recommended"]["values"] == {"kp": kp}
    code, j, _ = invoke("export", str(run), "--format", "json")
    assert json.loads(j)["parameters"]["kp"]["value"] == kp
    code, c, _ = invoke("export", str(run), "--format", "csv")
    assert c.splitlines()[1].startswith(f"kp,{kp!r},")
    code, st, _ = invoke("export", str(run), "--format", "st")
    assert f"TOY_LAG_KP : LREAL := {kp!r};" in st and st.rstrip().endswith("END_VAR")
    out = tmp_path / "gains.yaml"
    assert invoke("export", str(run), "-o", str(out))[0] == 0
    code, _, _ = invoke("dry-run", str(lag_profile), "--trials", "3", "--out",
                         str(tmp_path / "again"), "--baseline", str(out), "--json")
    assert code == 0
    first = read_journal(tmp_path / "again" / "journal.jsonl")[1]
    assert first["kind"] == "baseline" and first["candidate"] == {"kp": kp}


def test_export_refuses_a_bad_format_and_a_missing_run(tmp_path: Path) -> None:
    assert invoke("export", str(tmp_path / "nope"))[0] == 2
    code, _, err = invoke("export", str(tmp_path), "--format", "xml")
    assert code == 2 and "'xml' is not one of" in err


def test_profiles_validate_reports_ok_or_the_culprit(lag_profile: Path) -> None:
    code, out, _ = invoke("profiles", "validate", str(lag_profile))
    assert code == 0 and "ok" in out
    lag_profile.write_text(lag_profile.read_text().replace("plant: toy-lag", "plant: toy-lga"))
    code, _, err = invoke("profiles", "validate", str(lag_profile))
    assert code == 2 and "did you mean 'toy-lag'" in err


def _strip(path: Path) -> list[dict[str, object]]:
    return [{k: v for k, v in r.items() if k not in ("started", "ended")}
            for r in read_journal(path / "journal.jsonl")]


def _wait_for_lines(journal: Path, n: int, proc: subprocess.Popen[str],
                    limit: float = 60.0) -> None:
    deadline = time.monotonic() + limit  # only a hung run gets there
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_text().count("\n") >= n:
            return
        time.sleep(0.005)
    ended = f"the run ended (exit {proc.returncode})" if proc.poll() is not None else (
        f"the run hangs ({limit:g} s)")
    raise AssertionError(f"{journal} never reached {n} lines: {ended}")


@pytest.mark.parametrize(("after", "steps"), [(2, 1), (9, 120), (23, 190)])
def test_kill_9_then_resume_equals_an_unbroken_run(lag_profile: Path, tmp_path: Path,
                                                   after: int, steps: int) -> None:
    """Killed ``steps`` plant steps into the trial after ``after`` journal lines (a trial
    of the toy lag is about 200 steps: at its start, midway, near its end)."""
    args = ("--trials", "40", "--seed", "4", "--quiet")
    assert carlatune("dry-run", str(lag_profile), *args, "--out", str(tmp_path / "whole")
                     ).returncode == 0
    cut = tmp_path / "cut"
    proc, held = popen_held(cut / "journal.jsonl", after, steps, "dry-run", str(lag_profile),
                            *args, "--out", str(cut))
    assert kill_when_held(proc, held) == after
    assert proc.returncode == -signal.SIGKILL
    assert len(read_journal(cut / "journal.jsonl")) == after  # killed mid-trial
    r = carlatune("resume", str(cut), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["trials"] == 40
    assert _strip(cut) == _strip(tmp_path / "whole")


def test_fopdt_pid_killed_after_20_journal_lines_resumes_to_the_unbroken_run(
        tmp_path: Path) -> None:
    """kp, ki, kd: parameters whose order is not alphabetical, killed after 20 journal
    lines; then ``resume`` of the finished run changes nothing."""
    args = ("--trials", "120", "--seed", "5", "--quiet")
    assert carlatune("dry-run", "fopdt-pid", *args, "--out", str(tmp_path / "whole")
                     ).returncode == 0
    proc = popen("dry-run", "fopdt-pid", *args, "--out", str(tmp_path / "cut"))
    _wait_for_lines(tmp_path / "cut" / "journal.jsonl", 20, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(read_journal(tmp_path / "cut" / "journal.jsonl")) < 122, "killed too late"
    r = carlatune("resume", str(tmp_path / "cut"), "--json")
    assert r.returncode == 0, r.stderr
    assert _strip(tmp_path / "cut") == _strip(tmp_path / "whole")
    gains = yaml.safe_load((tmp_path / "cut" / "gains.yaml").read_text())
    again = carlatune("resume", str(tmp_path / "cut"), "--json")
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["best"] == {
        n: p["value"] for n, p in gains["parameters"].items()}


def test_sigterm_puts_back_what_the_plant_held_and_exits_130(lag_profile: Path,
                                                             tmp_path: Path) -> None:
    proc = popen("dry-run", str(lag_profile), "--trials", "100000", "--quiet", "--out",
                 str(tmp_path / "run"))
    _wait_for_lines(tmp_path / "run" / "journal.jsonl", 3, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    last = read_journal(tmp_path / "run" / "journal.jsonl")[-1]
    assert last["kind"] == "restore" and last["status"] == "ok"
    # the toy plant's own settings, as read before the first write
    assert last["written"] == {"kp": 0.0, "setpoint": 0.0, "start": 0.0}


def test_killed_at_random_instants_and_resumed_equals_an_unbroken_run(
        lag_profile: Path, tmp_path: Path) -> None:
    import random

    args = ("--trials", "30", "--seed", "6", "--quiet")
    assert carlatune("dry-run", str(lag_profile), *args, "--out", str(tmp_path / "whole")
                     ).returncode == 0
    # each kill: so many journal lines on from the last kill, then so many plant steps on
    # (a trial is about 200): mid-trial, just after a trial, or, 0 lines on, in a resume's
    # replay of the plant to where the journal left it; all land before the run's 32 lines
    rng = random.Random(14)
    plan = [(rng.randint(0, 3), rng.randint(1, 250)) for _ in range(4)]
    assert any(more == 0 for more, _ in plan[1:]), "no kill lands in a replay"
    cut = tmp_path / "cut"
    journal = cut / "journal.jsonl"
    command: tuple[str, ...] = ("dry-run", str(lag_profile), *args, "--out", str(cut))
    lines = 0
    for more, steps in plan:
        proc, held = popen_held(journal, lines + more, steps, *command)
        lines = kill_when_held(proc, held)
        assert len(read_journal(journal)) == lines
        command = ("resume", str(cut), "--quiet")
    r = carlatune(*command)
    assert r.returncode == 0, r.stderr
    assert _strip(cut) == _strip(tmp_path / "whole")
    last = _strip(cut)[-1]
    assert last["kind"] == "restore" and last["status"] == "ok"


def test_profiles_list_show_and_derivations() -> None:
    code, out, _ = invoke("profiles", "list")
    assert code == 0 and "linear-motor " in out and "linear-motor-modbus" in out
    code, out, _ = invoke("profiles", "show", "linear-motor")
    assert code == 0 and "name: linear-motor" in out
    code, out, _ = invoke("profiles", "derivations")
    assert code == 0 and out.startswith("tractor-slip-gains")
    r = carlatune("profiles", "list")
    assert r.returncode == 0 and "tractor-pid" in r.stdout
