"""The report of a run: PNG plots and one self-contained HTML page.

Everything comes from the run directory (profile copy, meta, journal, policy log,
checkpoint, recorded signals), read only, so a report can be made at any time: after a
finished run, during one, or after a crash (no verification trial, no restore line).

::

    OUT_DIR/                  (default RUN_DIR/report/)
      reward.png              reward per trial, failed trials marked, running best, baseline
      parameters.png          per parameter: samples, policy mean +-1 std (thesis Fig 6.9)
      density.png             per parameter: the final policy density (learners with one)
      phases.png              ESCARLA only: excluded interval per phase (thesis Fig 6.6)
      response.png            recorded signals, baseline vs verification trial
      report.html             summary table, the plots embedded, the journal

Plots use matplotlib (the ``plot`` extra) through ``Figure`` objects on the Agg canvas:
no pyplot state, never a display.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from carlatune import __version__
from carlatune.errors import CarlatuneError, UsageError
from carlatune.export import gains, run_profile
from carlatune.journal import (
    BeforeRecord,
    Kind,
    Record,
    Status,
    TrialRecord,
    read_journal,
    read_run_journal,
)
from carlatune.learners import learner_class
from carlatune.learners.base import Learner
from carlatune.profile import Profile
from carlatune.rundir import RunDir, atomic_write, start_values

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PLOT_EXTRA_HINT = "pip install 'carlatune[plot]'"
DPI = 110
#: points on which a density is drawn
DENSITY_POINTS = 801


def _figure_class() -> type[Figure]:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise UsageError(f"'carlatune report' needs matplotlib: {PLOT_EXTRA_HINT}") from None
    return Figure


# -- reading the run ------------------------------------------------------------------------

@dataclass
class RunData:
    """A run directory, read once: what every plot and the page draw from."""

    path: Path
    profile: Profile
    meta: dict[str, Any]
    records: list[Record]
    #: policy.jsonl, one entry per journal index (the last line of an index counts)
    policy: list[dict[str, Any]]
    checkpoint: dict[str, Any] | None
    learner: Learner | None
    #: the export as plain data (carlatune.export.gains)
    summary: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    def of_kind(self, kind: Kind) -> list[TrialRecord]:
        return [r for r in self.records if isinstance(r, TrialRecord) and r.kind == kind]

    @property
    def learn(self) -> list[TrialRecord]:
        return self.of_kind(Kind.LEARN)

    @property
    def baseline_values(self) -> dict[str, float]:
        return {n: p["baseline"] for n, p in self.summary["parameters"].items()}

    @property
    def recommended_values(self) -> dict[str, float]:
        return {n: p["value"] for n, p in self.summary["parameters"].items()}


def load_run(path: Path) -> RunData:
    """Read a run directory; UsageError when it is not one or holds no completed trial."""
    if not path.is_dir():
        raise UsageError(f"{path}: not a run directory (no such directory)")
    run = RunDir.existing(path)
    profile = run_profile(run)
    records = read_run_journal(run.journal_path,
                               started=start_values(run.meta()) is not None)
    ckpt = run.read_json("checkpoint.json")
    trials = [r for r in records if isinstance(r, TrialRecord)]
    if not any(r.kind == Kind.VERIFY for r in trials) and not ckpt:
        raise UsageError(f"{path}: no learning trial completed yet, nothing to report")
    learn_indices = {r.index for r in trials if r.kind == Kind.LEARN}
    by_index: dict[int, dict[str, Any]] = {}
    for line in read_journal(run.path / "policy.jsonl"):
        # lines past the journal belong to trials the journal does not hold (a torn run)
        if line.get("index") in learn_indices:
            by_index[line["index"]] = line
    data = RunData(path=path, profile=profile, meta=run.meta(), records=records,
                   policy=[by_index[i] for i in sorted(by_index)], checkpoint=ckpt,
                   learner=None, summary=gains(run))
    data.learner = _rebuild_learner(data)
    return data


def _rebuild_learner(data: RunData) -> Learner | None:
    ckpt = data.checkpoint
    if not isinstance(ckpt, dict) or "kind" not in ckpt or "learner" not in ckpt:
        data.notes.append("No learner checkpoint in the run: the final policy is not shown.")
        return None
    try:
        return learner_class(str(ckpt["kind"])).from_state(ckpt["learner"])
    except (CarlatuneError, KeyError, TypeError, ValueError) as err:
        # an edited or foreign checkpoint costs the report its policy plots, not the page
        data.notes.append(f"The learner could not be rebuilt from checkpoint.json ({err}): "
                          "the final policy is not shown.")
        return None


# -- plots ------------------------------------------------------------------------------------

def _text(text: str) -> str:
    """A profile's words (its name, parameters, signals, units) as plain text on a plot:
    matplotlib reads text between two ``$`` as mathtext, which drew ``pay $5 or $6`` in
    italics and failed on ``$$`` or ``a $\\frac$``; an escaped ``$`` is drawn as itself."""
    return text.replace("$", r"\$")


def _label(name: str, unit: str) -> str:
    return _text(f"{name} [{unit}]" if unit else name)


def _title(data: RunData, what: str) -> str:
    return _text(f"{data.profile.name}: {what}")


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = _figure_class()(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _reward(value: float | None) -> float:
    return float(value) if value is not None else math.nan


def plot_reward(data: RunData) -> Figure:
    learn = data.learn
    fig = _new_figure(8.0, 4.5)
    ax = fig.add_subplot()
    trials = np.array([r.trial for r in learn], dtype=float)
    ok = np.array([r.status == Status.OK for r in learn], dtype=bool)
    measured = np.array([_reward(r.measured_reward) for r in learn])
    told = np.array([_reward(r.reward) for r in learn])
    if ok.any():
        ax.plot(trials[ok], measured[ok], "o", ms=4, color="C0", label="learning trial")
    if (~ok).any():
        # a failed trial has no measured reward: it sits at the penalty the learner was told
        ax.plot(trials[~ok], told[~ok], "x", ms=7, mew=2, color="C3",
                label="failed / aborted (penalty told)")
    if len(learn):
        running = np.fmax.accumulate(np.where(ok, measured, np.nan))
        ax.step(trials, running, where="post", color="C1", lw=1.5, label="running best")
    base = data.of_kind(Kind.BASELINE)
    if base and base[0].measured_reward is not None:
        r = float(base[0].measured_reward)
        ax.axhline(r, color="C2", ls="--", lw=1.2, label=f"baseline ({r:.4g})")
    start = data.of_kind(Kind.START)
    if start and start[0].measured_reward is not None:
        r = float(start[0].measured_reward)
        ax.axhline(r, color="C5", ls=":", lw=1.2, label=f"start ({r:.4g})")
    verify = data.of_kind(Kind.VERIFY)
    if verify and verify[-1].measured_reward is not None:
        r = float(verify[-1].measured_reward)
        ax.plot([len(learn) + 1], [r], "*", ms=14, color="C4", mec="k",
                label=f"verification{_recommended(data, 'tuned')} ({r:.4g})")
    ax.set_xlabel("trial")
    ax.set_ylabel("reward (larger is better)")
    ax.set_title(_title(data, "reward per trial"))
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    return fig


def plot_parameters(data: RunData) -> Figure:
    params = list(data.profile.parameters.values())
    learn = data.learn
    fig = _new_figure(8.0, 1.0 + 2.4 * len(params))
    axes = fig.subplots(len(params), 1, sharex=True, squeeze=False)[:, 0]
    trials = np.array([r.trial for r in learn], dtype=float)
    ok = np.array([r.status == Status.OK for r in learn], dtype=bool)
    stats = [(line["trial"], line["policy"]) for line in data.policy if line.get("policy")]
    for ax, p in zip(axes, params, strict=True):
        values = np.array([float(r.candidate[p.name]) for r in learn])
        if ok.any():
            ax.plot(trials[ok], values[ok], "+", color="C0", ms=7, label="sampled")
        if (~ok).any():
            ax.plot(trials[~ok], values[~ok], "x", color="C3", ms=6, label="sampled, failed")
        mine = [(t, s[p.name]) for t, s in stats if p.name in s]
        if mine:
            t = np.array([m[0] for m in mine], dtype=float)
            mean = np.array([m[1]["mean"] for m in mine], dtype=float)
            std = np.array([m[1]["std"] for m in mine], dtype=float)
            ax.plot(t, mean, color="C1", lw=1.5, label="policy mean")
            ax.fill_between(t, mean - std, mean + std, color="C1", alpha=0.25,
                            label="policy mean \u00b1 1 std")
        else:
            ax.text(0.5, 0.5, "policy mean and std not recorded\n(the learner has no density)",
                    transform=ax.transAxes, ha="center", va="center", fontsize="small",
                    color="0.4")
        ax.axhline(p.low, color="k", ls=":", lw=1, label="bounds")
        ax.axhline(p.high, color="k", ls=":", lw=1)
        ax.axhline(data.baseline_values[p.name], color="C2", ls="--", lw=1.2, label="baseline")
        pad = 0.05 * (p.high - p.low)
        ax.set_ylim(p.low - pad, p.high + pad)
        ax.set_ylabel(_label(p.name, p.unit))
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small")
    axes[0].set_title(_title(data, "sampled parameters and policy"))
    axes[-1].set_xlabel("trial")
    return fig


def densities(data: RunData) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
    """Each parameter's final policy density on a grid over its bounds, or None when the
    learner has none."""
    if data.learner is None:
        return None
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for p in data.profile.parameters.values():
        x = np.linspace(p.low, p.high, DENSITY_POINTS)
        f = data.learner.density(p.name, x)
        if f is None:
            return None
        out[p.name] = (x, np.asarray(f, dtype=float))
    return out


def plot_density(data: RunData, curves: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> Figure:
    params = list(data.profile.parameters.values())
    fig = _new_figure(8.0, 0.8 + 2.2 * len(params))
    axes = fig.subplots(len(params), 1, squeeze=False)[:, 0]
    for ax, p in zip(axes, params, strict=True):
        x, f = curves[p.name]
        ax.plot(x, f, color="C0", lw=1.5, label="policy density")
        ax.fill_between(x, 0, f, color="C0", alpha=0.2)
        ax.axvline(data.recommended_values[p.name], color="C4", lw=1.5, label="recommended")
        ax.axvline(data.baseline_values[p.name], color="C2", ls="--", lw=1.2, label="baseline")
        ax.set_xlim(p.low, p.high)
        ax.set_ylim(bottom=0)
        ax.set_xlabel(_label(p.name, p.unit))
        ax.set_ylabel(_text(f"density [1/{p.unit}]") if p.unit and p.unit != "1"
                      else "density")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small")
    axes[0].set_title(_title(data, f"final policy density after {len(data.learn)} trials"))
    return fig


def phases(data: RunData) -> list[dict[str, Any]] | None:
    """ESCARLA's phase records (trials, action, average reward, intervals), else None."""
    get: Callable[[], list[dict[str, Any]]] | None = getattr(data.learner, "phases", None)
    if get is None:
        return None
    return list(get())


class _LabelOnce:
    """One legend entry per kind of mark, however many phases draw it."""

    def __init__(self) -> None:
        self.seen: set[str] = set()

    def __call__(self, label: str) -> str | None:
        if label in self.seen:
            return None
        self.seen.add(label)
        return label


def plot_phases(data: RunData, records: list[dict[str, Any]]) -> Figure:
    params = list(data.profile.parameters.values())
    n = len(records)
    fig = _new_figure(8.0, 1.0 + (0.5 + 0.45 * max(n, 1)) * len(params))
    axes = fig.subplots(len(params), 1, squeeze=False)[:, 0]
    ticks = [f"phase {ph['phase']}{' (best)' if ph.get('best') else ''}\n"
             f"{ph['trials']} trials, r\u0305 = {ph['average_reward']:.3g}" for ph in records]
    for ax, p in zip(axes, params, strict=True):
        once = _LabelOnce()
        for row, ph in enumerate(records):
            y = (row - 0.35, 0.7)
            cut = ph["excluded"].get(p.name)
            if cut is not None:
                lo, hi = cut
                ax.broken_barh([(lo, hi - lo)], y, color="k", label=once("excluded"))
            else:
                lo, hi = ph["interval"][p.name]
                ax.broken_barh([(lo, hi - lo)], y, facecolor="none", edgecolor="0.5",
                               hatch="//", label=once("interval, not excluded"))
            ax.plot([ph["action"][p.name]], [row], "o", color="C3", mec="w", zorder=3,
                    clip_on=False, label=once("converged action"))
        ax.axvline(data.baseline_values[p.name], color="C2", ls="--", lw=1, label="baseline")
        ax.set_xlim(p.low, p.high)
        ax.set_ylim(-0.6, n - 0.4)
        ax.set_yticks(range(n), ticks, fontsize="x-small")
        ax.invert_yaxis()
        ax.set_xlabel(_label(p.name, p.unit))
        ax.grid(axis="x", alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small")
    axes[0].set_title(_title(data, "ESCARLA phases and excluded intervals (eq 5.41)"))
    return fig


def _recommended(data: RunData, kind: str) -> str:
    """`` (recommended)`` after the label of the trial whose values the run recommends."""
    return " (recommended)" if data.summary["run"].get("recommends") == kind else ""


def response_trials(data: RunData) -> list[tuple[str, TrialRecord]]:
    """(label, record) of the trials to compare: the baseline, the start (a run given
    ``--start``), and the verification trial or, on a run that has none yet, its best
    learning trial."""
    out: list[tuple[str, TrialRecord]] = []
    base = data.of_kind(Kind.BASELINE)
    if base:
        out.append((f"baseline{_recommended(data, 'baseline')}", base[0]))
    start = data.of_kind(Kind.START)
    if start:
        out.append((f"start{_recommended(data, 'start')}", start[0]))
    verify = data.of_kind(Kind.VERIFY)
    if verify:
        out.append((f"verification{_recommended(data, 'tuned')}", verify[-1]))
    else:
        measured = [(r.measured_reward, r) for r in data.learn if r.measured_reward is not None]
        if measured:
            best = max(measured, key=lambda m: m[0])[1]
            out.append((f"best learning trial {best.trial} (no verification trial)", best))
    return out


def response_signals(data: RunData, traces: list[tuple[str, dict[str, np.ndarray]]]
                     ) -> list[str]:
    """The profile's signals that at least one of the compared trials recorded."""
    return [s for s in data.profile.signals if any(s in sig for _, sig in traces)]


def plot_response(data: RunData, traces: list[tuple[str, dict[str, np.ndarray]]]) -> Figure:
    names = response_signals(data, traces)
    fig = _new_figure(8.0, 0.8 + 2.0 * len(names))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    # by the label's first word: the baseline dashed, the start dotted, the tuned solid
    styles = {"baseline": {"color": "C2", "ls": "--"}, "start": {"color": "C5", "ls": ":"}}
    tuned = {"color": "C0", "ls": "-"}
    for ax, name in zip(axes, names, strict=True):
        for label, sig in traces:
            if name in sig and "t" in sig:
                ax.plot(sig["t"], sig[name], lw=1.4, label=label,
                        **styles.get(label.split()[0], tuned))
        ax.set_ylabel(_label(name, data.profile.signals[name].unit))
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    axes[0].set_title(_title(data, "recorded signals"))
    axes[-1].set_xlabel("time [s]")
    return fig


def response_traces(data: RunData) -> list[tuple[str, dict[str, np.ndarray]]]:
    """(label, recorded signals) of each trial of :func:`response_trials` that has them."""
    run = RunDir(data.path)
    out = []
    for label, rec in response_trials(data):
        sig = run.load_signals(rec.index)
        if sig is not None and len(sig.get("t", ())):
            out.append((label, sig))
    return out


# -- the page -----------------------------------------------------------------------------------

def _num(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int | float):
        return f"{value:.6g}"
    return str(value)


def _e(value: Any) -> str:
    return html.escape(_num(value), quote=True)


def _table(header: Iterable[str], rows: Iterable[Iterable[Any]], cls: str = "",
           row_class: Callable[[int], str] | None = None) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        (f'<tr class="{row_class(i)}">' if row_class else "<tr>")
        + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>"
        for i, row in enumerate(rows))
    attr = f' class="{cls}"' if cls else ""
    return f'<table{attr}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _values(values: Mapping[str, Any] | None) -> str:
    if not values:
        return ""
    return ", ".join(f"{k}={_num(v)}" for k, v in values.items())


def _summary_rows(data: RunData) -> list[tuple[str, Any]]:
    s, meta, prof = data.summary, data.meta, data.profile
    run = s["run"]
    state = {"verified": "finished", "not verified": "finished, not verified (stop.verify: "
             "false)"}.get(run["state"], "interrupted (no verification trial)")
    return [("profile", prof.name), ("description", prof.description),
            ("machine", prof.machine), ("mode", run["mode"]), ("seed", run["seed"]),
            ("learner", run["learner"]), ("trials", run["trials"]),
            ("trial budget", meta.get("trials")), ("failed", run["failed"]),
            ("state", state), ("recommends", run.get("recommendation", "")),
            ("values from before the run put back",
                                  "yes" if run["restored"] else "no"),
            ("convergence", run["convergence"]), ("profile hash", s["profile"]["hash"]),
            ("profile source", s["profile"]["source"]),
            ("run created", meta.get("created")), ("last trial ended", s["date"]),
            ("tool version (run)", meta.get("version")),
            ("tool version (report)", __version__)]


def _parameter_rows(data: RunData) -> list[tuple[Any, ...]]:
    return [(n, p["value"], p["baseline"], p["unit"], p["low"], p["high"])
            for n, p in data.summary["parameters"].items()]


def _measured_rows(data: RunData) -> list[tuple[Any, ...]]:
    labels = {"recommended": "verification" + _recommended(data, "tuned"),
              "best_trial": "best learning trial",
              "baseline": "baseline" + _recommended(data, "baseline")}
    if start_values(data.meta) is not None:
        labels["start"] = "start (--start)" + _recommended(data, "start")
    rows: list[tuple[Any, ...]] = []
    for key, label in labels.items():
        m = data.summary["measured"].get(key)
        if m is None:
            rows.append((label, "n/a", "", "not run", "", ""))
        else:
            rows.append((label, m["trial"], m["reward"], m["status"], _values(m["values"]),
                         _values(m["metrics"])))
    return rows


def _journal_rows(data: RunData) -> list[tuple[Any, ...]]:
    rows: list[tuple[Any, ...]] = []
    for r in data.records:
        if isinstance(r, TrialRecord):
            rows.append((r.index, r.kind.value, r.trial, r.status.value, r.measured_reward,
                         r.reward, _values(r.candidate or r.written), _values(r.metrics),
                         r.duration, r.error or "", r.ended))
        elif isinstance(r, BeforeRecord):  # what the machine held
            rows.append(("", r.kind.value, "", None, None, None, _values(r.values),
                         "", None, "", r.ended))
        else:
            rows.append(("", r.kind.value, "", r.status.value, None, None,
                         _values(r.written), "", None, r.error or "", r.ended))
    return rows


def _failed(record: Record) -> bool:
    """A journal line drawn as failed: a trial or restore attempt that was not ok."""
    return not isinstance(record, BeforeRecord) and record.status != Status.OK


_CSS = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1000px;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:left;vertical-align:top}
th{background:#f2f2f2}table.journal{font-size:.75em}table.journal td{white-space:nowrap}
tr.failed td{color:#b00}figure{margin:1em 0}img{max-width:100%}
figcaption{font-size:.85em;color:#555}.note{background:#fff8e0;padding:.4em .8em}
"""


def render_html(data: RunData, images: Mapping[str, tuple[str, bytes]]) -> str:
    """The page; ``images`` maps a file name to (caption, PNG bytes), embedded as data URIs
    so the page is one self-contained file."""
    e = html.escape
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>carlatune report: {e(data.profile.name)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>carlatune report: {e(data.profile.name)}</h1>",
        "<h2>Summary</h2>", _table(("", "value"), _summary_rows(data)),
        "<h2>Parameters</h2>",
        _table(("parameter", "recommended", "baseline", "unit", "low", "high"),
               _parameter_rows(data)),
        "<h2>Measured trials</h2>",
        _table(("trial", "number", "reward", "status", "values", "metrics"),
               _measured_rows(data)),
    ]
    if data.notes:
        parts.append("<h2>Notes</h2>")
        parts += [f'<p class="note">{e(n)}</p>' for n in data.notes]
    parts.append("<h2>Plots</h2>")
    for name, (caption, png) in images.items():
        uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
        parts.append(f'<figure><img src="{uri}" alt="{e(caption)}">'
                     f"<figcaption>{e(name)}: {e(caption)}</figcaption></figure>")
    parts += ["<h2>Journal</h2>",
              _table(("#", "kind", "trial", "status", "measured reward", "told reward",
                      "values", "metrics", "duration [s]", "error", "ended"),
                     _journal_rows(data), cls="journal",
                     row_class=lambda i: "failed" if _failed(data.records[i]) else ""),
              "</body></html>"]
    return "\n".join(parts) + "\n"


# -- the whole report ---------------------------------------------------------------------------

def build_report(run_path: Path, out_dir: Path | None = None) -> list[Path]:
    """Write the plots and report.html of the run at ``run_path`` into ``out_dir`` (default
    ``run_path/report``); returns the paths written, the page last."""
    _figure_class()  # fail before any work when matplotlib is missing
    data = load_run(run_path)
    out = out_dir if out_dir is not None else run_path / "report"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"{out}: cannot create the report folder: {err}") from err
    images: dict[str, tuple[str, bytes]] = {}

    def add(name: str, caption: str, fig: Figure) -> None:
        images[name] = (caption, _png(fig))

    add("reward.png", "reward per trial with the running best, the baseline and the "
        "verification trial", plot_reward(data))
    if not data.policy or not any(line.get("policy") for line in data.policy):
        data.notes.append("The learner recorded no policy mean and standard deviation "
                          "(it has no density): parameters.png shows the samples only.")
    add("parameters.png", "sampled values per trial with the policy mean \u00b1 1 std, "
        "bounds and baseline (as thesis Fig 6.9)", plot_parameters(data))
    curves = densities(data)
    if curves is not None:
        add("density.png", "the final policy density of each parameter",
            plot_density(data, curves))
    elif data.learner is not None:
        data.notes.append(f"The {data.learner.kind} learner has no policy density: "
                          "density.png is not drawn.")
    ph = phases(data)
    if ph:
        add("phases.png", "ESCARLA's phases: converged action, average reward and the "
            "interval excluded per parameter (as thesis Fig 6.6)", plot_phases(data, ph))
    elif ph is not None:
        data.notes.append("ESCARLA has not finished a phase yet: phases.png is not drawn.")
    traces = response_traces(data)
    if response_signals(data, traces):
        add("response.png", " vs ".join(label for label, _ in traces) + ": recorded signals",
            plot_response(data, traces))
    else:
        data.notes.append("No recorded signals found: response.png is not drawn.")
    written = []
    for name, (_, png) in images.items():
        atomic_write(out / name, png)
        written.append(out / name)
    atomic_write(out / "report.html", render_html(data, images))
    written.append(out / "report.html")
    return written
