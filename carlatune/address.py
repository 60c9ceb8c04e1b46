"""Where the machine is, given on the command line: an override of the profile's driver section.

``run`` and ``apply`` take ``--url``/``--device-id`` (Modbus) and ``--interface``/
``--channel``/``--bitrate`` (CAN). They become one small mapping merged over the profile's
``driver.<kind>`` section before the driver is built, so a flag wins over the profile (and
over the register map or CAN map file it names), which wins over python-can's own config
(``can.conf``/``CAN_*``, read only where the profile sets ``use_can_conf: true``). The run
records the mapping in meta.json (``address``), so that ``resume`` and ``apply RUN_DIR``
rebuild the same driver.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from carlatune.errors import UsageError
from carlatune.names import suggest
from carlatune.profile.model import Profile

#: the driver kind each flag belongs to, flag (as typed) by driver key
FLAGS: dict[str, dict[str, str]] = {
    "modbus": {"url": "--url", "device_id": "--device-id"},
    "can": {"interface": "--interface", "channel": "--channel", "bitrate": "--bitrate"},
}


#: the address a dry run's check of a field-bus driver section builds the run's driver with
#: (it opens nothing): where the machine is, is the run's to give (the profile, its map
#: file, or the flags above), so a profile that leaves it to ``run --url`` rehearses too
REHEARSAL: dict[str, dict[str, Any]] = {
    "modbus": {"url": "tcp://127.0.0.1:502"},
    "can": {"interface": "virtual", "channel": "rehearsal"},
}


def flag_of(key: str) -> str:
    for flags in FLAGS.values():
        if key in flags:
            return flags[key]
    return f"--{key.replace('_', '-')}"


def check(address: Mapping[str, Any], kind: str, profile_name: str) -> dict[str, Any]:
    """``address`` checked against a driver kind: every key a flag of that kind, every value
    one that kind takes. Returns it as the driver section takes it."""
    fits = FLAGS.get(kind, {})
    for key in address:
        if key not in fits:
            owner = next((k for k, f in FLAGS.items() if key in f), None)
            wanted = (f"a {owner} driver's" if owner else "no driver's")
            mine = (f"; its flags: {', '.join(fits.values())}" if fits
                    else "; it has no address to give")
            raise UsageError(f"{flag_of(key)}: is {wanted} address, and profile "
                             f"{profile_name!r} has a {kind} driver{mine}")
    out = dict(address)
    if "url" in out:
        from carlatune.drivers.modbus.url import parse_url

        out["url"] = str(parse_url(str(out["url"]), "--url"))
    if "interface" in out:
        from carlatune.drivers.can.bus import interfaces

        known = interfaces()
        if out["interface"] not in known:
            raise UsageError(f"--interface: unknown CAN interface {out['interface']!r}"
                             f"{suggest(str(out['interface']), known)}; known: "
                             f"{', '.join(known)}")
    if "channel" in out:
        out["channel"] = str(out["channel"])
    for key, low, high in (("device_id", 0, 255), ("bitrate", 1, 10_000_000)):
        if key in out:
            value = out[key]
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise UsageError(f"{flag_of(key)}: expected an integer in {low}..{high}, got "
                                 f"{value!r}")
    return out


def override(profile: Profile, address: Mapping[str, Any] | None) -> Profile:
    """``profile`` with ``address`` merged over its driver section (checked first)."""
    if not address:
        return profile
    checked = check(address, profile.driver_kind, profile.name)
    return dataclasses.replace(profile, driver_config={**profile.driver_config, **checked})


def addressed(profile: Profile, address: Mapping[str, Any] | None, *, dry_run: bool
              ) -> tuple[Profile, dict[str, Any] | None]:
    """The profile with the command line's address merged over its driver section, and that
    address as the section now holds it (what meta.json records); refused for a dry run,
    which opens no bus."""
    if not address:
        return profile, None
    if dry_run:
        raise UsageError(f"{', '.join(map(flag_of, address))}: a dry run opens no bus: its "
                         "plant is simulated")
    profile = override(profile, address)
    return profile, {k: profile.driver_config[k] for k in address}


def rehearsed(profile: Profile) -> Profile:
    """``profile`` with :data:`REHEARSAL`'s address for its driver kind (a kind without
    one: as it is)."""
    return override(profile, REHEARSAL.get(profile.driver_kind))
