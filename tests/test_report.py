from __future__ import annotations

import base64
import json
import logging
import shutil
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import pytest
from carlatune.drivers.sim.driver import SimDriver
from click.testing import CliRunner
from numpy.typing import NDArray

from carlatune.cli import main
from carlatune.journal import read_journal
from carlatune.learners.registry import LEARNERS
from carlatune.profile import parse_profile
from carlatune.report import (
    build_report,
    load_run,
    phases,
    plot_response,
    plot_reward,
    response_traces,
)
from carlatune.rundir import RunDir
from carlatune.tuner import Tuner
from tests.clihelp import carlatune
from tests.toys import LAG_PROFILE, LagPlant, RandomSearch

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class DensitySearch(RandomSearch):
    """Random search with a policy density: a bell on the best candidate, so that the
    report's policy band and density plot have something to draw."""

    kind = "density-search"

    def param_bounds(self) -> dict[str, tuple[float, float]]:
        return dict(self.bounds)

    def density(self, name: str, x: NDArray[np.float64]) -> NDArray[np.float64] | None:
        low, high = self.bounds[name]
        centre = self.best[1][name] if self.best else (low + high) / 2
        width = (high - low) / (2 + self.n)
        f: NDArray[np.float64] = np.exp(-0.5 * ((x - centre) / width) ** 2)
        return f / (width * np.sqrt(2 * np.pi))


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def profile_text(learner: str = "random-search", description: str = "a toy lag",
                 options: str = "{}") -> str:
    text = LAG_PROFILE.replace("description: a set-point step on a first-order lag, tuned "
                               "for IAE", f"description: {json.dumps(description)}")
    return text.replace("stop:", f"learner:\n  type: {learner}\n  options: {options}\nstop:")


@pytest.fixture
def toy_learners(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(LEARNERS, "random-search", RandomSearch)
    monkeypatch.setitem(LEARNERS, "density-search", DensitySearch)


def dry_run(tmp_path: Path, text: str, trials: int = 12, name: str = "run") -> Path:
    prof = tmp_path / f"{name}.yaml"
    prof.write_text(text)
    run = tmp_path / name
    code, _, err = invoke("dry-run", str(prof), "--trials", str(trials), "--out", str(run),
                          "--quiet")
    assert code == 0, err
    return run


HOSTILE = '<script>alert("x")</script> & <b>bold</b>'


@pytest.fixture(scope="module")
def density_report(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, str]]:
    """One finished dry run of a learner with a density, and the report's stdout."""
    tmp = tmp_path_factory.mktemp("density")
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(LEARNERS, "density-search", DensitySearch)
        run = dry_run(tmp, profile_text("density-search", HOSTILE), trials=15)
        code, out, err = invoke("report", str(run))
    assert code == 0, err
    yield run, out


def test_report_writes_every_plot_and_the_page(density_report: tuple[Path, str]) -> None:
    run, out = density_report
    names = ["reward.png", "parameters.png", "density.png", "response.png", "report.html"]
    assert out.splitlines() == [str(run / "report" / n) for n in names]
    for name in names[:-1]:
        data = (run / "report" / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 1000, name


def test_pngs_open_with_matplotlib(density_report: tuple[Path, str]) -> None:
    from matplotlib.image import imread

    run, _ = density_report
    img = imread(run / "report" / "parameters.png")
    # 8 inches wide at 110 dpi, RGBA
    assert img.shape[1] == 880 and img.shape[2] == 4 and img.shape[0] > 200
    # not a blank canvas
    assert float(img[..., :3].std()) > 0.05


def test_the_page_embeds_every_png_and_escapes_the_run_text(
        density_report: tuple[Path, str]) -> None:
    run, _ = density_report
    page = (run / "report" / "report.html").read_text()
    for name in ("reward.png", "parameters.png", "density.png", "response.png"):
        encoded = base64.b64encode((run / "report" / name).read_bytes()).decode()
        assert f'src="data:image/png;base64,{encoded}"' in page, name
    assert page.count("<img ") == 4 and 'src="reward.png' not in page
    assert "<script" not in page and "<b>bold" not in page
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &lt;b&gt;bold" in page


def test_the_summary_table_names_values_units_rewards_and_provenance(
        density_report: tuple[Path, str]) -> None:
    run, _ = density_report
    page = (run / "report" / "report.html").read_text()
    export = json.loads(invoke("export", str(run), "--format", "json")[1])
    kp = export["parameters"]["kp"]
    assert f"<td>kp</td><td>{kp['value']:.6g}</td><td>1</td><td>1</td>" in page
    assert f"<td>{export['profile']['hash']}</td>" in page
    base = export["measured"]["baseline"]
    assert f"<td>baseline</td><td>0</td><td>{base['reward']:.6g}</td><td>ok</td>" in page
    assert "<td>dry-run</td>" in page and "<td>finished</td>" in page
    # the journal: the machine's values before, baseline, 15 learning trials,
    # verification, restore
    journal = page[page.index("<h2>Journal</h2>"):]
    assert journal.count("<tr class=") == 19
    assert "<td>before</td>" in journal


def test_policy_band_comes_from_the_last_line_of_each_index(tmp_path: Path,
                                                           toy_learners: None) -> None:
    run = dry_run(tmp_path, profile_text("density-search"), trials=6)
    lines = read_journal(run / "policy.jsonl")
    assert lines and all(line["policy"] for line in lines)
    # a resume re-tells trial 3 and journals its policy again: that later line counts
    again = {**lines[2], "policy": {"kp": {"mean": 7.5, "std": 0.25}}}
    with open(run / "policy.jsonl", "a") as fh:
        fh.write(json.dumps(again) + "\n")
    data = load_run(run)
    assert [p["index"] for p in data.policy] == [1, 2, 3, 4, 5, 6]
    assert data.policy[2]["policy"]["kp"] == {"mean": 7.5, "std": 0.25}


def test_a_learner_without_a_density_is_said_in_the_page(tmp_path: Path,
                                                         toy_learners: None) -> None:
    run = dry_run(tmp_path, profile_text("random-search"), trials=5)
    written = build_report(run, tmp_path / "out")
    assert [p.name for p in written] == ["reward.png", "parameters.png", "response.png",
                                         "report.html"]
    page = (tmp_path / "out" / "report.html").read_text()
    assert "The random-search learner has no policy density" in page
    assert "recorded no policy mean and standard deviation" in page
    assert not (run / "report").exists()


def test_a_checkpoint_the_learner_cannot_read_costs_only_the_policy_plots(
        tmp_path: Path) -> None:
    run = dry_run(tmp_path, profile_text("carla"), trials=4)
    ckpt = json.loads((run / "checkpoint.json").read_text())
    ckpt["learner"] = {"kind": "carla", "agents": "garbled"}
    (run / "checkpoint.json").write_text(json.dumps(ckpt))
    code, out, err = invoke("report", str(run))
    assert code == 0, err
    assert "density.png" not in out and "report.html" in out
    page = (run / "report" / "report.html").read_text()
    assert "The learner could not be rebuilt from checkpoint.json" in page


def test_a_torn_signals_file_leaves_its_trace_out_of_the_response(
        density_report: tuple[Path, str], tmp_path: Path,
        caplog: pytest.LogCaptureFixture) -> None:
    # signals are not fsynced trial by trial: after a power cut one may be cut short
    run = tmp_path / "run"
    shutil.copytree(density_report[0], run)
    data = load_run(run)
    baseline_index = next(r["index"] for r in data.records if r["kind"] == "baseline")
    target = run / "signals" / f"{baseline_index:04d}.npz"
    target.write_bytes(target.read_bytes()[:40])
    with caplog.at_level(logging.WARNING, logger="carlatune.rundir"):
        labels = [label for label, _ in response_traces(data)]
    assert labels == ["verification (recommended)"]
    assert "unreadable signals" in caplog.text and target.name in caplog.text


def test_the_response_compares_baseline_and_verification(density_report: tuple[Path, str]
                                                         ) -> None:
    data = load_run(density_report[0])
    traces = response_traces(data)
    assert [label for label, _ in traces] == ["baseline", "verification (recommended)"]
    axes = plot_response(data, traces).axes
    assert [ax.get_ylabel() for ax in axes] == ["y", "done"]
    assert axes[-1].get_xlabel() == "time [s]"
    baseline_line = axes[0].get_lines()[0]
    assert np.allclose(baseline_line.get_ydata(), traces[0][1]["y"])


def test_escarla_run_gets_the_phases_plot(tmp_path: Path) -> None:
    opts = "{cov_window: 10, max_phase_trials: 10, max_phases: 2}"
    run = dry_run(tmp_path, profile_text("escarla", options=opts), trials=25)
    written = build_report(run)
    assert run / "report" / "phases.png" in written
    data = load_run(run)
    assert len(phases(data) or []) == 2
    page = (run / "report" / "report.html").read_text()
    assert "phases.png: ESCARLA" in page


def test_failed_trials_are_marked_apart(tmp_path: Path, toy_learners: None) -> None:
    # y settles at kp/(1+kp): above 0.94 (kp > 15.7) the plant reads NaN and the trial fails;
    # with this seed a few trials fail, never three in a row (which would end the run)
    text = profile_text("random-search").replace(
        "plant: toy-lag", "plant: toy-lag\n    options: {fail_above: 0.94}")
    run = dry_run(tmp_path, text, trials=12)
    data = load_run(run)
    failed = [r for r in data.learn if r["status"] != "ok"]
    assert failed and len(failed) < len(data.learn)
    labels = [line.get_label() for line in plot_reward(data).axes[0].get_lines()]
    assert "failed / aborted (penalty told)" in labels and "learning trial" in labels
    build_report(run)
    page = (run / "report" / "report.html").read_text()
    assert page.count('<tr class="failed">') == len(failed)


def _interrupted_run(path: Path, after: int) -> Path:
    """A run killed after ``after`` learning trials: no verification, no restore line."""
    prof = parse_profile(LAG_PROFILE, source=Path("lag.yaml"))
    run = RunDir.create(path, prof.text, {"mode": "dry-run", "seed": 1, "trials": 50})

    def stop(rec: Mapping[str, object], tuner: Tuner) -> None:
        if len(tuner.learn_records()) >= after:
            raise KeyboardInterrupt

    with run, SimDriver(LagPlant(), seed=5) as driver:
        tuner = Tuner(prof, driver, RandomSearch(prof.bounds, seed=1), run, trials=50,
                      progress=stop)
        with pytest.raises(KeyboardInterrupt):
            tuner.tune()
    # a kill -9 leaves no restore line, and maybe a torn last line
    lines = run.journal_path.read_text().splitlines(keepends=True)
    assert json.loads(lines[-1])["kind"] == "restore"
    run.journal_path.write_text("".join(lines[:-1]) + '{"kind": "lea')
    return path


def test_an_interrupted_run_still_reports(tmp_path: Path, toy_learners: None) -> None:
    run = _interrupted_run(tmp_path / "run", after=4)
    code, out, err = invoke("report", str(run), "-o", str(tmp_path / "rep"))
    assert code == 0, err
    assert out.splitlines()[-1] == str(tmp_path / "rep" / "report.html")
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "interrupted (no verification trial)" in page
    assert "best learning trial" in page and "(no verification trial)" in page
    assert page[page.index("<h2>Journal</h2>"):].count("<tr class=") == 6
    # the report only reads: the torn line is still there for resume to repair
    assert run.joinpath("journal.jsonl").read_text().endswith('{"kind": "lea')


def test_not_a_run_dir_is_one_line_and_exit_2(tmp_path: Path) -> None:
    r = carlatune("report", str(tmp_path))
    assert r.returncode == 2
    assert r.stderr == f"carlatune: error: {tmp_path}: not a run directory (no profile.yaml)\n"
    code, _, err = invoke("report", str(tmp_path / "missing"))
    assert code == 2 and "not a run directory" in err


def test_a_run_with_no_trial_yet_is_refused(tmp_path: Path) -> None:
    prof = parse_profile(LAG_PROFILE, source=Path("lag.yaml"))
    RunDir.create(tmp_path / "run", prof.text, {"mode": "dry-run"}).release()
    code, _, err = invoke("report", str(tmp_path / "run"))
    assert code == 2 and "no learning trial completed yet" in err


def test_missing_matplotlib_names_the_extra(density_report: tuple[Path, str],
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    run, _ = density_report
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    code, out, err = invoke("report", str(run), "-o", str(run / "again"))
    assert code == 2 and out == ""
    assert err == ("carlatune: error: 'carlatune report' needs matplotlib: "
                   "pip install 'carlatune[plot]'\n")
    assert not (run / "again").exists()


def test_report_through_a_subprocess(tmp_path: Path, toy_learners: None) -> None:
    run = _interrupted_run(tmp_path / "run", after=3)
    r = carlatune("report", str(run))
    assert r.returncode == 0, r.stderr
    assert [Path(p).name for p in r.stdout.splitlines()] == [
        "reward.png", "parameters.png", "response.png", "report.html"]
    assert all(Path(p).is_file() for p in r.stdout.splitlines())
    # the torn last line is dropped with a warning, not a traceback
    assert "dropping a torn last line" in r.stderr and "Traceback" not in r.stderr
