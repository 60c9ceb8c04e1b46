"""A tuned result that does not beat the baseline is said so, and the gains file recommends
the baseline values (the tuned ones stay visible)."""

from __future__ import annotations

import csv
import io
import json
from contextlib import redirect_stdout
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import yaml
from click.testing import CliRunner

from carlatune import session
from carlatune.cli import main
from carlatune.journal import read_journal


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def lose_verification(run: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Make the run's verification trial score below its baseline trial (the journal's
    verify line edited), as a real run whose tuned values lost would have it."""
    path = run / "journal.jsonl"
    records = read_journal(path)
    base = next(r for r in records if r["kind"] == "baseline")
    verify = next(r for r in records if r["kind"] == "verify")
    verify["measured_reward"] = base["measured_reward"] - 1.0
    path.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
    return verify, base


def test_an_export_whose_verification_lost_recommends_the_baseline(lag_profile: Path,
                                                                    tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert invoke("dry-run", str(lag_profile), "--trials", "5", "--out", str(run), "-q")[0] == 0
    verify, base = lose_verification(run)
    code, text, err = invoke("export", str(run))
    assert code == 0, err
    data = yaml.safe_load(text)
    assert data["run"]["recommends"] == "baseline"
    assert data["run"]["recommendation"] == (
        f"baseline (the verification trial scored {verify['measured_reward']:.6g}, the "
        f"baseline {base['measured_reward']:.6g})")
    assert "# recommends baseline (" in text
    kp = data["parameters"]["kp"]
    assert kp["value"] == kp["baseline"] == 1.0
    assert kp["tuned"] == verify["candidate"]["kp"] != 1.0
    assert data["measured"]["recommended"]["values"] == verify["candidate"]
    code, st, _ = invoke("export", str(run), "--format", "st")
    assert "(* recommends baseline (" in st and "TOY_LAG_KP : LREAL := 1.0;" in st
    code, c, _ = invoke("export", str(run), "--format", "csv")
    assert c.splitlines()[1].startswith("kp,1.0,")


def test_the_summary_says_when_the_tuned_values_lost(lag_profile: Path) -> None:
    from carlatune.commands.tune import _finish
    from carlatune.profile import load_profile
    from carlatune.tuner import Summary

    plan = cast(session.Plan, SimpleNamespace(profile=load_profile(lag_profile),
                                              mode=session.DRY_RUN))

    def printed(**kw: Any) -> str:
        fields: dict[str, Any] = {"run_dir": "r", "trials": 5, "best": {"kp": 2.0},
                                  "failed": 0, "stopped_by": "budget", "restored": True,
                                  "verified": True, **kw}
        with redirect_stdout(io.StringIO()) as out:
            _finish(Summary(**fields), plan, False)
        return out.getvalue()

    lost = printed(best_reward=-88.5, baseline_reward=-77.5)
    assert ("the tuned values did not beat the baseline (-88.5 vs -77.5): the gains file "
            "recommends the baseline") in lost
    assert "did not beat" in printed(best_reward=-77.5, baseline_reward=-77.5)
    assert "did not beat" in printed(best_reward=None, baseline_reward=-77.5)
    assert "did not beat" not in printed(best_reward=-70.0, baseline_reward=-77.5)
    # without a verification trial the best learning trial is no verdict
    assert "did not beat" not in printed(best_reward=-88.5, baseline_reward=-77.5,
                                         verified=False)


def test_a_tuned_result_that_wins_is_recommended(lag_profile: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    code, out, err = invoke("dry-run", str(lag_profile), "--trials", "10", "--out", str(run))
    assert code == 0, err
    assert "did not beat the baseline" not in out
    data = yaml.safe_load((run / "gains.yaml").read_text())
    verify = next(r for r in read_journal(run / "journal.jsonl") if r["kind"] == "verify")
    assert data["run"]["recommends"] == "tuned"
    assert data["run"]["recommendation"].startswith("tuned (the verification trial scored ")
    assert data["parameters"]["kp"]["value"] == verify["candidate"]["kp"] != 1.0


def test_every_written_value_is_in_every_format(tmp_path: Path) -> None:
    """The tractor learns its slip; the kp, kd, ki its controller needs are derived from it
    and belong in the gains file as much as the slip does."""
    run = tmp_path / "run"
    assert invoke("dry-run", "tractor", "--trials", "2", "--out", str(run), "-q")[0] == 0
    records = read_journal(run / "journal.jsonl")
    written = next(r for r in records if r["kind"] == "verify")["written"]
    at_baseline = next(r for r in records if r["kind"] == "baseline")["written"]
    assert set(written) == {"slip", "kp", "kd", "ki"}
    forms = {fmt: invoke("export", str(run), "--format", fmt)[1]
             for fmt in ("yaml", "json", "csv", "st")}
    for data in (yaml.safe_load(forms["yaml"]), json.loads(forms["json"])):
        writes = data["writes"]
        assert {c: w["value"] for c, w in writes.items()} == written
        assert {c: w["baseline"] for c, w in writes.items()} == at_baseline
        assert writes["kp"]["from"] == "derived.gains.kp (tractor-slip-gains)"
        assert writes["slip"]["from"] == "parameters.slip" and writes["slip"]["high"] == 1.0
    rows = [r for r in csv.DictReader(io.StringIO(forms["csv"])) if r["row"] == "write"]
    assert {r["parameter"]: float(r["value"]) for r in rows} == written
    for channel, value in written.items():
        assert f"TRACTOR_WRITE_{channel.upper()} : LREAL := {value!r};" in forms["st"]
