"""The restore's account is the machine's truth: ``verified: true`` and "put back: yes, read
back" only when the machine holds the values from before the run, the start edge included.

Over Modbus, a proxy between ``carlatune run`` and the served linear motor hits the
restore's own ``start = 0`` write (the first after stroke went back to the operator's
value): its answer is lost after the device applied it, or the device is sent start = 1
instead. The test reads the served registers directly. Over CAN (python-can's ``virtual``
bus) nothing can be read back, and the journal says so."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from carlatune.drivers.registry import driver_class
from carlatune.drivers.serve.can import CanPlantServer

from carlatune.journal import read_journal
from carlatune.profile import parse_profile
from carlatune.restore import put_back_text
from carlatune.rundir import RunDir
from carlatune.tuner import Tuner
from tests.modbus_proxy import DROP_REPLY, FORWARD, ModbusProxy, float_write, with_float
from tests.served import journal, profile_copy, run, serving, summary
from tests.served_machine import START, STROKE, edit, held, set_stroke
from tests.toy_plant import NAME, ServedCan, ToyLag, free_port, toy_maps, toy_profile
from tests.toys import RandomSearch

pytestmark = pytest.mark.slow
OPERATOR = {"stroke": 0.7, "start": 0.0}


class RestoreStart:
    """Picks the restore's ``start = 0`` writes: those after stroke was written back to the
    operator's value (no trial writes exactly that float32), and does ``action`` to the
    first ``times`` of them."""

    def __init__(self, action: str, times: int) -> None:
        self.action, self.times = action, times
        self.stroke: float | None = None
        self.seen = 0

    def __call__(self, pdu: bytes) -> str | bytes:
        write = float_write(pdu)
        if write is None:
            return FORWARD
        address, value = write
        if address == STROKE:
            self.stroke = value
        if address == START and value == 0.0 and self.stroke is not None and \
                abs(self.stroke - OPERATOR["stroke"]) < 1e-6:
            self.seen += 1
            if self.seen <= self.times:
                return with_float(pdu, 1.0) if self.action == "start=1" else self.action
        return FORWARD


def restores(run_dir: Path) -> list[dict[str, object]]:
    return [r for r in journal(run_dir) if r["kind"] == "restore"]


@pytest.mark.timeout(90)
@pytest.mark.parametrize("retries", [1, 0])
def test_a_lost_answer_to_the_start_edge_write_is_told_as_it_is(tmp_path: Path,
                                                                retries: int) -> None:
    port = free_port()
    url = f"tcp://127.0.0.1:{port}"
    rule = RestoreStart(DROP_REPLY, times=1)
    with serving("linear-motor", "--modbus", url, "--time-scale", "20",
                 log=tmp_path / "serve.log"), ModbusProxy(("127.0.0.1", port), rule) as proxy:
        set_stroke(url, OPERATOR["stroke"])
        profile = profile_copy("linear-motor-modbus", tmp_path, url=proxy.url, time_scale=20.0,
                               timeout=0.2, retries=retries, backoff=0.05)
        out = run("run", str(profile), "--yes", "--json", "--quiet", "--trials", "2",
                  "--out", str(tmp_path / "run"))
        machine = held(url)
    assert proxy.dropped == 1 and rule.seen == 2  # applied, answer lost; sent again
    assert machine == OPERATOR
    assert out.returncode == 0, out.stderr
    lines = restores(tmp_path / "run")
    if retries:  # the driver's own retry: one attempt of the restore
        assert [(r["attempt"], r["status"]) for r in lines] == [(1, "ok")]
    else:  # the restore's next attempt, half a second later
        assert [(r["attempt"], r["status"]) for r in lines] == [(1, "failed"), (2, "ok")]
        assert "writing 0 to 'start' (holding 2, float32): no answer within 0.2 s" in str(
            lines[0]["error"])
        assert "trying again in 0.5 s" in out.stderr
    assert lines[-1]["verified"] is True and lines[-1]["unverified"] == []
    result = summary(out)
    assert result["restored"] is True and result["not_put_back"] == []


@pytest.mark.timeout(90)
def test_a_start_edge_the_device_does_not_keep_is_not_called_put_back(tmp_path: Path) -> None:
    """Every restore's start = 0 reaches the device as start = 1: the read-back sees it, the
    journal says verified false naming start, the run ends with exit 5 after its window."""
    port = free_port()
    url = f"tcp://127.0.0.1:{port}"
    rule = RestoreStart("start=1", times=10_000)
    with serving("linear-motor", "--modbus", url, "--time-scale", "20",
                 log=tmp_path / "serve.log"), ModbusProxy(("127.0.0.1", port), rule) as proxy:
        set_stroke(url, OPERATOR["stroke"])
        profile = edit(profile_copy("linear-motor-modbus", tmp_path, url=proxy.url,
                                    time_scale=20.0, timeout=0.2, retries=1, backoff=0.05),
                       safety={"restore_window": 1})
        out = run("run", str(profile), "--yes", "--trials", "2", "--out", str(tmp_path / "run"))
        machine = held(url)
    assert machine == {"stroke": 0.7, "start": 1.0}  # what the device holds
    assert out.returncode == 5, out.stderr
    assert "values from before the run put back: NO: not put back: start" in out.stdout
    assert ("the values from before the run could not be put back on start within the 1 s "
            "restore window (") in out.stderr
    lines = restores(tmp_path / "run")
    assert len(lines) >= 2 and rule.seen == len(lines)
    for r in lines:
        assert r["status"] == "failed" and r["verified"] is False
        assert r["not_put_back"] == ["start"] and r["error"] == "read back start = 1 (wrote 0)"


# -- CAN ---------------------------------------------------------------------------------------
@pytest.fixture
def can_bus(tmp_path: Path) -> Iterator[tuple[str, CanPlantServer]]:
    toy_maps(tmp_path)
    with ServedCan(ToyLag(episode=0.3)) as served:
        yield served.channel, served.server


@pytest.mark.timeout(60)
def test_over_can_the_restore_is_sent_and_said_not_read_back(
        tmp_path: Path, can_bus: tuple[str, CanPlantServer]) -> None:
    channel, served = can_bus
    text = toy_profile("toy-can", {"can": {"map": f"{NAME}.can.yaml", "interface": "virtual",
                                           "channel": channel, "bus_options": {},
                                           "timeout": 1.0}},
                       trial={"duration": 1.5}, safety={"restore": {"u": 0.0}}, seed=1)
    prof = parse_profile(text, source=tmp_path / "toy-can.yaml")
    config = dict(prof.driver_config)
    driver = driver_class("can").from_config(config, base_dir=tmp_path)
    run_dir = RunDir.create(tmp_path / "run", prof.text, {})
    with run_dir, driver:
        result = Tuner(prof, driver, RandomSearch(prof.bounds, seed=3), run_dir,
                       trials=2).tune()
    lines = read_journal(tmp_path / "run" / "journal.jsonl")
    assert lines[0]["kind"] == "before" and lines[0]["read"] == []
    last = lines[-1]
    assert last["kind"] == "restore" and last["status"] == "ok"
    assert last["verified"] is None and last["unverified"] == ["gain", "u", "start"]
    assert last["not_put_back"] == []
    assert result.restored and result.unverified == ["gain", "u", "start"]
    assert put_back_text(result.unverified) == (
        "yes, sent; not read back: gain, u, start (the medium cannot tell)")
    # the frames reached the machine: the profile's values, sent
    deadline = time.monotonic() + 5
    while served.latched != {"u": 0.0, "gain": 1.0, "start": 0.0}:
        assert time.monotonic() < deadline, served.latched
        time.sleep(0.02)
