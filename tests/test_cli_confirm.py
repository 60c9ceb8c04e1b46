"""The confirmation before a real run writes: refused without a terminal, declined, and
what it says of a resumed run."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from carlatune.cli import main
from carlatune.journal import read_journal
from tests.clihelp import in_terminal, kill_when_held, popen_held


def test_without_a_terminal_it_refuses_as_bad_input(lag_profile: Path, tmp_path: Path) -> None:
    r = CliRunner().invoke(main, ["run", str(lag_profile), "--out", str(tmp_path / "run")])
    assert r.exit_code == 2
    assert r.stderr.splitlines()[-1] == (
        "carlatune: error: refusing to write to a machine without confirmation: run in a "
        "terminal or pass --yes")
    assert not (tmp_path / "run").exists()


def test_declined_writes_nothing_and_exits_0(lag_profile: Path, tmp_path: Path) -> None:
    r = in_terminal("run", str(lag_profile), "--out", str(tmp_path / "run"), typed="n\n")
    assert r.returncode == 0, r.stderr
    # (the answer's echo and its newline go to the terminal, not to the captured stderr)
    assert r.stderr.endswith("write to the simulated plant and start tuning? [y/N]: "
                             "carlatune: declined: nothing written\n")
    assert r.stdout == ""
    assert not (tmp_path / "run").exists()


def test_end_of_input_at_the_prompt_is_an_interruption(lag_profile: Path,
                                                       tmp_path: Path) -> None:
    # Ctrl-D at the prompt: the terminal's end-of-file character
    r = in_terminal("run", str(lag_profile), "--out", str(tmp_path / "run"), typed="\x04")
    assert r.returncode == 130, r.stderr
    assert r.stderr.splitlines()[-1] == "carlatune: interrupted"
    assert not (tmp_path / "run").exists()


def test_a_resumed_run_says_how_many_trials_are_done(lag_profile: Path,
                                                     tmp_path: Path) -> None:
    run = tmp_path / "run"
    proc, held = popen_held(run / "journal.jsonl", 5, 50, "run", str(lag_profile), "--yes",
                            "--trials", "10", "--quiet", "--out", str(run))
    assert kill_when_held(proc, held) == 5
    journal = (run / "journal.jsonl").read_bytes()
    done = sum(r["kind"] == "learn" for r in read_journal(run / "journal.jsonl"))
    assert 0 < done < 10
    r = in_terminal("resume", str(run), typed="n\n")
    assert r.returncode == 0, r.stderr
    first = r.stderr.splitlines()[0]
    assert f": {done} of 10 trials done, {10 - done} to go, through the sim driver" in first
    # declined: the run directory is as the kill left it
    assert (run / "journal.jsonl").read_bytes() == journal
