"""A profile's comments say what its values mean; what a benchmark measured with them lives
in docs/performance.md and docs/machines/ (``carlatune bench machines`` prints it), so that
a change of a default rewrites no profile."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROFILES = sorted((ROOT / "profiles").glob("*.yaml"))

#: the words a measurement is reported in
MEASURED = re.compile(r"\bseeds?\b|\bmedian\b|\bquartiles?\b|\b\d+ of \d+\b|\btimes the\b"
                      r"|\bbefore the default\b|performance\.md", re.IGNORECASE)


def comments(text: str) -> list[tuple[int, str]]:
    """(line number, comment) of every YAML comment (a ``#`` outside quotes)."""
    out = []
    for number, line in enumerate(text.splitlines(), 1):
        quote = None
        for i, ch in enumerate(line):
            if quote:
                quote = None if ch == quote else quote
            elif ch in "'\"":
                quote = ch
            elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
                out.append((number, line[i + 1:].strip()))
                break
    return out


@pytest.mark.parametrize("path", PROFILES, ids=[p.name for p in PROFILES])
def test_a_profile_comment_reports_no_measurement(path: Path) -> None:
    found = [f"{path.name}:{n}: {c}" for n, c in comments(path.read_text(encoding="utf-8"))
             if MEASURED.search(c)]
    assert found == []


def test_the_check_finds_a_measurement_in_a_comment() -> None:
    text = ('learner:   # over 20 seeds the cost was 1.000 of the LQR\'s\n'
            'a: "# not a comment"\n'
            '  # beat SIMC in 19 of 20 runs\n')
    assert [n for n, c in comments(text) if MEASURED.search(c)] == [1, 3]
    assert len(PROFILES) > 20
