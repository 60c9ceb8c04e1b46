"""The run directory defends itself: its lock is taken before any file in it is written
and is never a symlink or other non-regular file; a journal with a line deleted, repeated
or moved is refused naming the line; a killed write's temporary files are cleaned on
resume; an unusable checkpoint is rebuilt from the journal; a profile's name never puts a
run outside ``runs/`` and never breaks a report."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from carlatune.cli import main
from carlatune.errors import RunLocked, UsageError
from carlatune.journal import Record, read_journal, read_run_journal
from carlatune.rundir import NAME_BYTES, RunDir, default_path, dir_name
from tests.clihelp import ROOT, carlatune
from tests.toys import LAG_PROFILE

#: a dry run that waits at a barrier before it starts (``ready`` written, then ``go``
#: awaited), and, once it holds the run directory, until ``release`` exists: two of them
#: start at once, and the one that won is still holding the folder when the other ends
RACER = """
import sys, time
from pathlib import Path
sys.path.insert(0, {root!r})
from carlatune.drivers.sim.plant import register_plant
register_plant("toy-lag", "tests.toys:LagPlant")
from carlatune import tuner
from carlatune.cli import main
ready, go, release = (Path(a) for a in sys.argv[1:4])
del sys.argv[1:4]
sys.argv[0] = "carlatune"
tune = tuner.Tuner.tune
def held(self):
    while not release.exists():
        time.sleep(0.01)
    return tune(self)
tuner.Tuner.tune = held
ready.touch()
while not go.exists():
    time.sleep(0.001)
main()
"""
#: a bound on a wait only a hung process reaches (never a measure of speed)
HUNG = 120.0


def invoke(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stdout, r.stderr


def strip(records: list[Record]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.to_json().items() if k not in ("started", "ended")}
            for r in records]


def _wait(what: str, done: Any) -> None:
    deadline = time.monotonic() + HUNG
    while not done():
        if time.monotonic() > deadline:
            pytest.fail(f"{what} did not happen within {HUNG:g} s: a process hangs")
        time.sleep(0.01)


# -- the lock is taken before anything is written ------------------------------------------

def _racers(tmp_path: Path, out: Path, round_: int) -> tuple[dict[int, subprocess.Popen[str]],
                                                             Path]:
    """Two dry runs on ``out``, seeds 1 and 2, each from its own copy of the profile (so
    the folder shows whose files it holds), released together from a barrier."""
    go, release = tmp_path / f"go-{round_}", tmp_path / f"release-{round_}"
    procs: dict[int, subprocess.Popen[str]] = {}
    ready: list[Path] = []
    for seed in (1, 2):
        profile = tmp_path / f"lag-{seed}.yaml"
        profile.write_text(LAG_PROFILE + f"# started with seed {seed}\n")
        ready.append(tmp_path / f"ready-{round_}-{seed}")
        procs[seed] = subprocess.Popen(
            [sys.executable, "-c", RACER.format(root=str(ROOT)), str(ready[-1]), str(go),
             str(release), "dry-run", str(profile), "--seed", str(seed), "--trials", "3",
             "--quiet", "--out", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    _wait("both dry runs getting to the barrier", lambda: all(r.exists() for r in ready))
    go.touch()
    return procs, release


@pytest.mark.slow
@pytest.mark.parametrize("round_", range(3))
def test_two_dry_runs_started_at_once_on_one_new_out_one_wins(tmp_path: Path,
                                                               round_: int) -> None:
    out = tmp_path / "run"
    procs, release = _racers(tmp_path, out, round_)
    try:
        _wait("one of the two ending", lambda: any(p.poll() is not None
                                                   for p in procs.values()))
        loser = next(s for s, p in procs.items() if p.poll() is not None)
        winner = 3 - loser
        _, err = procs[loser].communicate()
        assert procs[loser].returncode == 6, err
        assert err == (f"carlatune: error: {out}: another carlatune process is working on "
                       "this run\n")
        # what the winner wrote before its first trial, all its own
        assert json.loads((out / "meta.json").read_text())["seed"] == winner
        assert (out / "profile.yaml").read_text().endswith(f"seed {winner}\n")
    finally:
        release.touch()
        for p in procs.values():
            p.communicate(timeout=HUNG)
    assert procs[winner].returncode == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["seed"] == winner and meta["profile_source"].endswith(f"lag-{winner}.yaml")
    assert (out / "profile.yaml").read_text() == (tmp_path / f"lag-{winner}.yaml").read_text()
    assert [r["kind"] for r in read_journal(out / "journal.jsonl")] == [
        "before", "baseline", "learn", "learn", "learn", "verify", "restore"]


def test_a_folder_being_created_is_refused_as_locked(tmp_path: Path) -> None:
    with RunDir.create(tmp_path / "run", LAG_PROFILE, {"seed": 1}):
        with pytest.raises(RunLocked):
            RunDir.create(tmp_path / "run", "other", {"seed": 2})
        with pytest.raises(RunLocked):
            RunDir.existing(tmp_path / "run").__enter__()
    assert json.loads((tmp_path / "run" / "meta.json").read_text()) == {"seed": 1}
    assert (tmp_path / "run" / "profile.yaml").read_text() == LAG_PROFILE


def test_a_folder_of_someone_elses_gets_no_lock_file(tmp_path: Path) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="exists and is not empty"):
        RunDir.create(tmp_path / "mine", LAG_PROFILE, {})
    assert os.listdir(tmp_path / "mine") == ["notes.txt"]


def test_a_folder_a_refused_process_left_a_lock_in_is_a_new_run(tmp_path: Path) -> None:
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "lock").touch()
    RunDir.create(tmp_path / "run", LAG_PROFILE, {}).release()
    assert (tmp_path / "run" / "meta.json").is_file()


# -- the lock is a regular file of the run's own ---------------------------------------------

def _run_with_lock(tmp_path: Path, lag_profile: Path) -> Path:
    run = tmp_path / "run"
    code, _, err = invoke("dry-run", str(lag_profile), "--trials", "3", "--out", str(run),
                          "--quiet")
    assert code == 0, err
    (run / "lock").unlink()
    return run


@pytest.mark.parametrize("kind", ["symlink", "dangling symlink", "hard link", "fifo",
                                  "folder"])
def test_a_lock_that_is_not_a_regular_file_is_refused(tmp_path: Path, lag_profile: Path,
                                                      kind: str) -> None:
    run = _run_with_lock(tmp_path, lag_profile)
    target = tmp_path / "precious.txt"
    target.write_text("not to be truncated\n")
    lock = run / "lock"
    if kind == "symlink":
        lock.symlink_to(target)
    elif kind == "dangling symlink":
        lock.symlink_to(tmp_path / "created-through-the-link")
    elif kind == "hard link":
        os.link(target, lock)
    elif kind == "fifo":
        os.mkfifo(lock)
    else:
        lock.mkdir()
    journal = (run / "journal.jsonl").read_bytes()
    # --force: whichever values the short run's gains file recommends, apply gets to the lock
    for command in (("resume", str(run)), ("apply", str(run), "--yes", "--force")):
        code, _, err = invoke(*command)
        assert code == 2, err
        assert err.startswith(f"carlatune: error: {lock}: ") and "refused" in err
        assert err.count("\n") == 1
    assert target.read_text() == "not to be truncated\n"
    assert not (tmp_path / "created-through-the-link").exists()
    assert (run / "journal.jsonl").read_bytes() == journal
    assert not (run / "apply.jsonl").exists()


def test_a_symlinked_lock_in_a_new_folder_is_refused(tmp_path: Path) -> None:
    target = tmp_path / "precious.txt"
    target.write_text("kept\n")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "lock").symlink_to(target)
    with pytest.raises(UsageError, match="a symlink, not a run's lock: refused"):
        RunDir.create(tmp_path / "run", LAG_PROFILE, {})
    assert target.read_text() == "kept\n"
    assert os.listdir(tmp_path / "run") == ["lock"]


# -- the journal: a line deleted, repeated or moved ------------------------------------------

@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dry run of 8 learning trials: before, baseline, learn 1..8, verify, restore."""
    folder = tmp_path_factory.mktemp("finished")
    profile = folder / "lag.yaml"
    profile.write_text(LAG_PROFILE)
    code, _, err = invoke("dry-run", str(profile), "--trials", "8", "--seed", "4", "--out",
                          str(folder / "run"), "--quiet")
    assert code == 0, err
    return folder / "run"


def _edited(finished: Path, tmp_path: Path, edit: str) -> tuple[Path, int]:
    """A copy of ``finished`` with its journal edited; the line (from 1) at which the
    damage shows. Line 1 is 'before', 2 the baseline, 3 + k learning trial k + 1."""
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    journal = run / "journal.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    if edit == "deleted":            # learning trial 3 gone
        del lines[4]
        line = 5
    elif edit == "repeated":         # learning trial 3 twice
        lines.insert(5, lines[4])
        line = 6
    elif edit == "moved":            # learning trials 3 and 4 swapped
        lines[4], lines[5] = lines[5], lines[4]
        line = 5
    elif edit == "baseline deleted":
        del lines[1]
        line = 2
    elif edit == "before repeated":
        lines.insert(3, lines[0])
        line = 4
    elif edit == "a trial after the verification":
        lines.insert(11, lines[9])
        line = 12
    else:
        raise AssertionError(edit)
    journal.write_text("".join(lines))
    return run, line


EDITS = ["deleted", "repeated", "moved", "baseline deleted", "before repeated",
         "a trial after the verification"]


@pytest.mark.parametrize("edit", EDITS)
def test_a_journal_with_a_line_deleted_repeated_or_moved_is_refused(
        finished: Path, tmp_path: Path, edit: str) -> None:
    run, line = _edited(finished, tmp_path, edit)
    journal = run / "journal.jsonl"
    with pytest.raises(UsageError, match=rf"^{journal}:{line}: journal out of sequence: "):
        read_run_journal(journal)
    # the plain reading (policy, apply lines) knows no trial order
    assert read_journal(journal)


@pytest.mark.parametrize("command", ["resume", "export", "report"])
@pytest.mark.parametrize("edit", ["deleted", "repeated", "moved"])
def test_resume_report_and_export_refuse_it_in_one_line(
        finished: Path, tmp_path: Path, edit: str, command: str) -> None:
    if command == "report":
        pytest.importorskip("matplotlib")
    run, line = _edited(finished, tmp_path, edit)
    (run / "gains.yaml").unlink()
    (run / "checkpoint.json").unlink()  # no cache to lean on: resume reads the journal
    before = (run / "journal.jsonl").read_bytes()
    code, out, err = invoke(command, str(run))
    assert code == 2, err
    assert err.startswith(f"carlatune: error: {run / 'journal.jsonl'}:{line}: journal out "
                          "of sequence: ")
    assert err.count("\n") == 1 and out == ""
    assert (run / "journal.jsonl").read_bytes() == before
    assert not (run / "gains.yaml").exists() and not (run / "report").exists()


@pytest.mark.parametrize("command", ["resume", "export", "report"])
@pytest.mark.parametrize("target", ["another run's journal", "nothing"])
def test_a_journal_that_is_a_symlink_is_refused_and_its_target_left_alone(
        finished: Path, tmp_path: Path, command: str, target: str) -> None:
    if command == "report":
        pytest.importorskip("matplotlib")
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    other = tmp_path / "other.jsonl"
    if target != "nothing":
        shutil.copy(finished / "journal.jsonl", other)
    journal = run / "journal.jsonl"
    journal.unlink()
    journal.symlink_to(other)
    before = other.read_bytes() if other.exists() else None
    for name in ("gains.yaml", "checkpoint.json"):
        (run / name).unlink()
    code, out, err = invoke(command, str(run))
    assert code == 2, err
    assert err == f"carlatune: error: {journal}: a symlink, not the run's own file: " \
        "refused (a run directory holds its records itself)\n"
    assert out == ""
    assert (other.read_bytes() if other.exists() else None) == before
    assert journal.is_symlink()
    assert not (run / "gains.yaml").exists() and not (run / "report").exists()


def test_a_torn_last_line_is_still_dropped_and_the_run_resumed(finished: Path,
                                                               tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    lines = (run / "journal.jsonl").read_text().splitlines(keepends=True)
    # killed while writing learning trial 6: five whole trials and half a line
    (run / "journal.jsonl").write_text("".join(lines[:7]) + lines[7][:40])
    for name in ("checkpoint.json", "gains.yaml"):
        (run / name).unlink()
    code, _, err = invoke("resume", str(run), "--quiet")
    assert code == 0, err
    assert strip(read_run_journal(run / "journal.jsonl")) == \
        strip(read_run_journal(finished / "journal.jsonl"))


# -- the checkpoint: a cache, rebuilt from the journal; a killed write's temporaries ---------

@pytest.mark.parametrize("checkpoint", ["{not json", '{"told": 3}', '["a list"]',
                                        '{"told": 3, "learner": {"kind": "other"}}'])
def test_an_unusable_checkpoint_is_rebuilt_from_the_journal(
        finished: Path, tmp_path: Path, checkpoint: str) -> None:
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    lines = (run / "journal.jsonl").read_text().splitlines(keepends=True)
    (run / "journal.jsonl").write_text("".join(lines[:7]))  # killed after trial 5
    (run / "checkpoint.json").write_text(checkpoint)
    (run / "gains.yaml").unlink()
    r = carlatune("resume", str(run), "--quiet")
    assert r.returncode == 0, r.stderr
    assert "checkpoint not used" in r.stderr and "rebuilt from the journal" in r.stderr
    assert strip(read_run_journal(run / "journal.jsonl")) == \
        strip(read_run_journal(finished / "journal.jsonl"))


def test_a_checkpoint_told_of_more_trials_than_the_journal_holds_is_refused(
        finished: Path, tmp_path: Path) -> None:
    """The journal's last lines deleted: nothing in the journal shows it (a crash leaves
    the same), but the checkpoint, written after the lines it counts, does."""
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    journal = run / "journal.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[:7]))  # learning trials 6, 7, 8 and the rest gone
    assert json.loads((run / "checkpoint.json").read_text())["told"] == 8
    before = journal.read_bytes()
    code, _, err = invoke("resume", str(run), "--quiet")
    assert code == 2, err
    assert err == (f"carlatune: error: {journal}: 5 learning trials, but checkpoint.json was "
                   "written after 8: lines were deleted from the journal's end; the journal "
                   "is the run's record and is not carried on without them\n")
    assert journal.read_bytes() == before


def test_a_killed_writes_temporary_files_are_removed_on_resume(finished: Path,
                                                               tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    lines = (run / "journal.jsonl").read_text().splitlines(keepends=True)
    (run / "journal.jsonl").write_text("".join(lines[:7]))
    for name in ("checkpoint.json", "gains.yaml"):
        (run / name).unlink()
    # what a kill -9 inside atomic_write leaves (tempfile.mkstemp's names)
    stale = [run / ".checkpoint.json.k2j_9xqa.tmp", run / ".meta.json.abcdefgh.tmp",
             run / "signals" / ".0006.npz.z0_aq8lm.tmp"]
    for path in stale:
        path.write_text('{"told": 99, "torn')
    kept = [run / "notes.tmp", run / ".notes.tmp", run / ".notes.txt.abcdefgh.tmp",
            run / "signals" / "mine.txt"]
    for path in kept:
        path.write_text("the user's")
    code, _, err = invoke("resume", str(run), "--quiet")
    assert code == 0, err
    assert [p for p in stale if p.exists()] == []
    assert all(p.read_text() == "the user's" for p in kept)
    assert strip(read_run_journal(run / "journal.jsonl")) == \
        strip(read_run_journal(finished / "journal.jsonl"))


# -- a profile's name decides no path outside runs/ ------------------------------------------

@pytest.mark.parametrize(("name", "expected"), [
    ("../../x", "_.._x"),
    ("/abs/olute", "_abs_olute"),
    ("a/b\\c", "a_b_c"),
    ("..", "run"),
    (".", "run"),
    ("", "run"),
    (".hidden", "hidden"),
    ("nul\x00here", "nul_here"),
    ("bell\x07tab\tnewline\nesc\x1b", "bell_tab_newline_esc_"),
    ("right\u202eto-left", "right_to-left"),
    ("two words", "two_words"),
    ("pay $5 <b>'x'</b> (a|b)*", "pay_$5_<b>'x'<_b>_(a|b)*"),
    ("Pumpe-Süd", "Pumpe-Süd"),
])
def test_a_name_becomes_one_safe_directory_name(name: str, expected: str) -> None:
    assert dir_name(name) == expected


def test_a_long_name_is_cut_whole_characters_within_the_limit() -> None:
    cut = dir_name("ü" * 200)
    assert cut == "ü" * (NAME_BYTES // 2) and len(cut.encode()) <= NAME_BYTES


@pytest.mark.parametrize("name", ["../../x", "/abs/x", "..", "a/../../b", "\x00", "-x"])
def test_the_default_run_directory_is_always_inside_runs(tmp_path: Path, name: str) -> None:
    path = default_path(name, tmp_path / "runs")
    assert path.parent == tmp_path / "runs"
    assert path.resolve().parent == (tmp_path / "runs").resolve()


def test_a_dry_run_named_to_escape_lands_in_runs(tmp_path: Path) -> None:
    profile = tmp_path / "escape.yaml"
    profile.write_text(LAG_PROFILE.replace("name: toy-lag", 'name: "../../escape"'))
    work = tmp_path / "deep" / "work"
    work.mkdir(parents=True)
    r = carlatune("dry-run", str(profile), "--trials", "2", "--quiet", cwd=work)
    assert r.returncode == 0, r.stderr
    made = list((work / "runs").iterdir())
    assert len(made) == 1 and made[0].name.startswith("_.._escape-")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep", "escape.yaml"]


@pytest.mark.parametrize("name", ["a $\\frac$ b", "$$", "x $^$ \\$y$ <script>&amp;",
                                  "(a|b)*[z]{2}\\1"])
def test_shell_html_or_regex_characters_in_a_name_do_not_break_report(
        tmp_path: Path, name: str) -> None:
    pytest.importorskip("matplotlib")
    import html

    profile = tmp_path / "odd.yaml"
    profile.write_text(LAG_PROFILE.replace("name: toy-lag", f"name: {json.dumps(name)}")
                       .replace('unit: "1"', 'unit: "$/$"'))
    run = tmp_path / "run"
    code, _, err = invoke("dry-run", str(profile), "--trials", "3", "--out", str(run),
                          "--quiet")
    assert code == 0, err
    code, out, err = invoke("report", str(run))
    assert code == 0, err
    assert out.splitlines()[-1] == str(run / "report" / "report.html")
    page = (run / "report" / "report.html").read_text()
    assert f"<h1>carlatune report: {html.escape(name)}</h1>" in page
    code, out, err = invoke("export", str(run), "--format", "json")
    assert code == 0 and json.loads(out)["profile"]["name"] == name


def test_plot_text_is_never_mathtext() -> None:
    pytest.importorskip("matplotlib")
    from matplotlib import cbook

    from carlatune.report import _label, _text

    for text in ("$$", "a $x$ b", "\\$a$", "$", "no dollar"):
        assert not cbook.is_math_text(_text(text))
        assert not cbook.is_math_text(_label(text, "$/$"))
