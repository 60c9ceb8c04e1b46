"""A served Modbus device refuses half a value: a write that covers part of a float32 (one
register of two, or a run that ends inside one) gets exception 2 and changes nothing."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from pymodbus.client import ModbusTcpClient

from tests.toy_plant import ServedModbus, free_port

ILLEGAL_ADDRESS = 2


@pytest.fixture
def served() -> Iterator[tuple[ServedModbus, ModbusTcpClient]]:
    with ServedModbus(f"tcp://127.0.0.1:{free_port()}") as srv:
        client = ModbusTcpClient(srv.url.host, port=srv.url.port, timeout=2, retries=0)
        assert client.connect()
        try:
            yield srv, client
        finally:
            client.close()


def held(srv: ServedModbus, client: ModbusTcpClient, name: str) -> float:
    reg = srv.device.registers[name]
    answer = client.read_holding_registers(reg.address, count=reg.size, device_id=1)
    assert not answer.isError()
    return reg.decode(list(answer.registers))


def write_whole(srv: ServedModbus, client: ModbusTcpClient, **values: float) -> None:
    for name, value in values.items():
        reg = srv.device.registers[name]
        assert not client.write_registers(reg.address, reg.encode(value),
                                          device_id=1).isError()


@pytest.mark.timeout(30)
@pytest.mark.parametrize(("function", "address", "words"), [
    (6, 0, [0x4000]),          # the first half of u (float32 at holding 0-1)
    (6, 1, [0x0000]),          # its second half
    (16, 1, [0x3F80, 0x0000]),  # the second half of u and the first of gain
    (16, 0, [0x4000, 0x0000, 0x3F80]),  # u whole, then half of gain
])
def test_a_write_of_part_of_a_float_is_refused_and_changes_nothing(
        served: tuple[ServedModbus, ModbusTcpClient], function: int, address: int,
        words: list[int]) -> None:
    srv, client = served
    write_whole(srv, client, u=1.25, gain=0.5)
    if function == 6:
        answer = client.write_register(address, words[0], device_id=1)
    else:
        answer = client.write_registers(address, words, device_id=1)
    assert answer.isError() and answer.exception_code == ILLEGAL_ADDRESS
    assert (held(srv, client, "u"), held(srv, client, "gain")) == (1.25, 0.5)
    # the connection and the device go on: whole values are still taken
    write_whole(srv, client, u=2.0)
    assert held(srv, client, "u") == 2.0


@pytest.mark.timeout(30)
def test_a_write_of_whole_values_is_taken(served: tuple[ServedModbus, ModbusTcpClient]
                                          ) -> None:
    srv, client = served
    u, gain = srv.device.registers["u"], srv.device.registers["gain"]
    answer = client.write_registers(u.address, [*u.encode(3.0), *gain.encode(1.5)],
                                    device_id=1)
    assert not answer.isError()
    assert (held(srv, client, "u"), held(srv, client, "gain")) == (3.0, 1.5)
