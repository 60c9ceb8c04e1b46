"""docs/safety.md states the fault suite's numbers ("The fault suite"): each test's count of
cases, as pytest collects them, and the total. Counted here from the tests' own
parametrizations, so that a case added or dropped cannot leave the page behind."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

from tests import test_faults_lost_answers, test_faults_outages, test_faults_signals
from tests.served import ROOT

MODULES = (test_faults_outages, test_faults_lost_answers, test_faults_signals)


def cases(test: Callable[..., Any]) -> int:
    """How many cases pytest makes of a test: the product of its parametrizations."""
    marks = [m for m in getattr(test, "pytestmark", []) if m.name == "parametrize"]
    return math.prod(len(m.args[1]) for m in marks)


def suite() -> dict[str, int]:
    return {name: cases(obj) for module in MODULES for name, obj in vars(module).items()
            if name.startswith("test_") and callable(obj)}


def test_the_counts_are_the_collected_ones() -> None:
    counts = suite()
    assert counts["test_an_outage_is_waited_out"] == 2 * 2 * 5  # machines, phases, outages
    assert counts["test_a_signal_at_a_random_instant"] == 2 * 4 * 2  # machines, signals, n


def test_safety_md_states_the_fault_suite_numbers() -> None:
    text = (ROOT / "docs" / "safety.md").read_text()
    section = text[text.index("**The fault suite**"):]
    section = section[:section.index("\n## ")]
    stated = {m[1]: int(m[2]) for m in re.finditer(r"`(test_\w+)\[[^\]]*\]`:\s+(\d+)\s+cases",
                                                  section)}
    counts = suite()
    assert stated == counts
    assert f"{sum(counts.values())} cases in" in " ".join(section.split())
