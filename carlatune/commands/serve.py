"""``carlatune serve MACHINE --modbus [URL] | --can [SPEC]``: a simulated machine on a real bus."""

from __future__ import annotations

import click

from carlatune.clitypes import POSITIVE, SEED


@click.command("serve")
@click.argument("machine")
@click.option("--modbus", "modbus", is_flag=False, flag_value="", default=None,
              metavar="[URL]", help="Serve over Modbus: tcp://host:port or "
              "rtu:/dev/ttyX?baudrate=19200; alone, where the machine's profile points.")
@click.option("--device-id", type=click.IntRange(0, 255), default=None,
              help="Modbus: the unit id served (default: the register map's, else 1).")
@click.option("--can", "can", is_flag=False, flag_value="", default=None,
              metavar="[SPEC]", help="Serve over CAN: interface:channel[,key=value], e.g. "
              "udp_multicast:239.74.163.2,port=43113; alone, where the profile points.")
@click.option("--time-scale", type=POSITIVE, default=1.0, show_default=True,
              help="Machine seconds per wall-clock second.")
@click.option("--seed", type=SEED, default=None, help="Seed of the plant's noise.")
def serve(machine: str, modbus: str | None, device_id: int | None, can: str | None,
          time_scale: float, seed: int | None) -> None:
    """Serve a simulated MACHINE over Modbus or CAN, in wall-clock time.

    \b
    A CAN bus's bitrate goes in its SPEC: --can pcan:PCAN_USBBUS1,bitrate=500000.
    \b
    SIGTERM stops it normally (exit 0); Ctrl-C stops it as an interruption (exit 130).
    """
    from carlatune.drivers.serve.run import serve_machine

    serve_machine(machine, modbus=modbus, can=can, device_id=device_id, time_scale=time_scale,
                  seed=seed, on_ready=lambda text: click.echo(text))
