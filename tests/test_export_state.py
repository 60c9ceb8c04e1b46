"""Every export form says whether the run was verified, ended unverified, or is unfinished."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import yaml
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.export import STATES
from carlatune.journal import read_journal
from tests.clihelp import kill_when_held, popen_held
from tests.toys import LAG_PROFILE


def exported(run: Path) -> dict[str, str]:
    out = {}
    for fmt in ("yaml", "json", "csv", "st"):
        r = CliRunner().invoke(main, ["export", str(run), "--format", fmt])
        assert r.exit_code == 0, r.output
        out[fmt] = r.stdout
    return out


def states(forms: dict[str, str]) -> set[str]:
    """The run's state as each form states it (one value if they agree)."""
    rows = list(csv.DictReader(io.StringIO(forms["csv"])))
    found = {yaml.safe_load(forms["yaml"])["run"]["state"],
             json.loads(forms["json"])["run"]["state"], *(r["run_state"] for r in rows)}
    header = forms["st"].splitlines()[0]
    found |= {s for s in STATES if f"trials, run {s}," in header}
    return found


def dry_run(tmp_path: Path, text: str, *args: str) -> Path:
    profile = tmp_path / "p.yaml"
    profile.write_text(text)
    run = tmp_path / "run"
    r = CliRunner().invoke(main, ["dry-run", str(profile), "--out", str(run), "-q", *args])
    assert r.exit_code == 0, r.output
    return run


def test_a_verified_run(lag_profile: Path, tmp_path: Path) -> None:
    run = dry_run(tmp_path, LAG_PROFILE, "--trials", "4")
    forms = exported(run)
    assert states(forms) == {"verified"}
    assert json.loads(forms["json"])["run"]["finished"] is True
    # nothing to warn of: no comment beyond the header
    assert forms["yaml"].splitlines()[1].startswith("carlatune_gains:")
    assert forms["st"].splitlines()[1] == "VAR_GLOBAL CONSTANT"
    assert yaml.safe_load((run / "gains.yaml").read_text())["run"]["state"] == "verified"


def test_a_run_without_verification(tmp_path: Path) -> None:
    run = dry_run(tmp_path, LAG_PROFILE.replace("trials: 20", "trials: 20\n  verify: false"),
                  "--trials", "4")
    forms = exported(run)
    assert states(forms) == {"not verified"}
    assert forms["yaml"].splitlines()[1] == f"# run not verified: {STATES['not verified']}"
    assert forms["st"].splitlines()[1] == f"(* {STATES['not verified']} *)"
    assert json.loads(forms["json"])["run"]["finished"] is True


def test_a_run_stopped_by_convergence_without_verification(tmp_path: Path) -> None:
    text = LAG_PROFILE.replace("trials: 20", "trials: 20\n  verify: false\n  convergence: 0.05")
    run = dry_run(tmp_path, text, "--trials", "200")
    learned = [r for r in read_journal(run / "journal.jsonl") if r["kind"] == "learn"]
    assert len(learned) < 200  # stopped by the rule, not the budget
    assert states(exported(run)) == {"not verified"}


def test_a_killed_run_is_unfinished(lag_profile: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    proc, held = popen_held(run / "journal.jsonl", 4, 50, "dry-run", str(lag_profile),
                            "--trials", "10", "--quiet", "--out", str(run))
    assert kill_when_held(proc, held) == 4
    forms = exported(run)
    assert states(forms) == {"unfinished"}
    assert json.loads(forms["json"])["run"]["finished"] is False
    assert forms["yaml"].splitlines()[1] == f"# run unfinished: {STATES['unfinished']}"
    assert forms["st"].splitlines()[1] == f"(* {STATES['unfinished']} *)"


def test_stopped_during_its_verification_is_unfinished(lag_profile: Path,
                                                       tmp_path: Path) -> None:
    # every learning trial done and the values put back, but no verification trial: as
    # SIGTERM during the verification leaves it; resume would run the verification
    run = dry_run(tmp_path, LAG_PROFILE, "--trials", "3")
    journal = run / "journal.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(line for line in lines if '"kind": "verify"' not in line))
    assert [r["kind"] for r in read_journal(journal)][-2:] == ["learn", "restore"]
    forms = exported(run)
    assert states(forms) == {"unfinished"}
    assert json.loads(forms["json"])["run"]["finished"] is False
