"""A live progress line for long runs: trial, reward, best so far, convergence.

Drawn on a terminal only (as pip and black do): when stderr is not a terminal, or with
``--quiet``, nothing is printed until the final summary.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from carlatune.tuner import Tuner


class Progress:
    WIDTH = 20

    def __init__(self, total: int, *, stream: TextIO | None = None,
                 enabled: bool | None = None) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self._drawn = False

    def line(self, rec: dict[str, Any], tuner: Tuner) -> str:
        done = tuner.learned
        filled = int(self.WIDTH * done / max(self.total, 1))
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        reward = rec["measured_reward"]
        shown = f"{reward:10.4g}" if reward is not None else f"{rec['status']:>10}"
        best = f"{tuner.best_seen:10.4g}" if tuner.best_seen is not None else " " * 10
        label = {"baseline": "baseline", "verify": "verify"}.get(rec["kind"],
                                                                   f"{done:>4}/{self.total}")
        return (f"[{bar}] {label:>9}  reward {shown}  best {best}  "
                f"conv {tuner.learner.convergence():4.2f}")

    def __call__(self, rec: dict[str, Any], tuner: Tuner) -> None:
        if not self.enabled:
            return
        self.stream.write("\r" + self.line(rec, tuner) + "\033[K")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False
