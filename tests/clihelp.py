"""Running the real command line in a subprocess, with the test plants registered."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

BOOT = ("import sys; sys.path.insert(0, {root!r}); "
        "from carlatune.drivers.sim.plant import register_plant; "
        "register_plant('toy-lag', 'tests.toys:LagPlant'); "
        "from carlatune.cli import main; sys.argv[0] = 'carlatune'; main()")


def command(*args: str) -> list[str]:
    return [sys.executable, "-c", BOOT.format(root=str(ROOT)), *args]


def carlatune(*args: str, **kw: Any) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run(command(*args), capture_output=True, text=True, env=env,
                          timeout=120, **kw)


def popen(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
