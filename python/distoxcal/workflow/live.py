"""What every live session on the instrument does around its shots, in one place.

A guided calibration (:mod:`~distoxcal.workflow.guided`) and an instrument check
(:mod:`~distoxcal.workflow.checking`) both switch calibration mode on and read it back, take a
shot from the host where the family allows (laser on, a moment, measure: as TopoDroid takes a
remote calibration shot, calibration.md 7.1), and switch the mode off at the end, on Ctrl-C and
on an error, telling rather than raising when the link is already gone.
"""

from __future__ import annotations

import time

from distoxcal.device import Device, DeviceError
from distoxcal.errors import OptionError
from distoxcal.instruments import Version, family

__all__ = ["check_remote_shot", "mode_off", "mode_on", "remote_shot", "remote_shot_allowed"]


def remote_shot_allowed(family_name: str, firmware: str | Version | None) -> tuple[bool, str]:
    """Whether the registry lets this family and firmware take a shot on command, and why not.

    A family whose remote shot depends on the firmware names the first one that has it; the
    device layer refuses the others when asked (the A3 has none)."""
    return family(family_name).accepts_remote_shot(firmware)


def check_remote_shot(remote: bool, family_name: str | None,
                      firmware: str | Version | None) -> None:
    """Refuse ``--remote-shot`` on a family or firmware that takes no shot on command.

    Raises
    ------
    OptionError
        ``--remote-shot``, with why not.

    """
    if remote and family_name is not None:
        ok, why = remote_shot_allowed(family_name, firmware)
        if not ok:
            raise OptionError("--remote-shot", True, f"an instrument that takes a shot on "
                              f"command: {why}")


def mode_on(device: Device) -> None:
    """Switch calibration mode on and read it back.

    Raises
    ------
    DeviceError
        The mode read back is off.

    """
    if not device.set_calibration_mode(True):
        raise DeviceError(f"{device.family.title}: calibration mode did not come on (read back "
                          "off)")


def mode_off(device: Device, notes: list[str]) -> bool | None:
    """Switch calibration mode off; whether it reads back off (None: the link is gone, and
    ``notes`` says so)."""
    try:
        return not device.set_calibration_mode(False)
    except DeviceError as e:
        notes.append(f"calibration mode could not be switched off: {e}")
        return None


def remote_shot(device: Device) -> None:
    """Take a shot from the host: laser on (0x36), a moment for it to come on, then measure
    (0x38, or the settings' trigger). The device layer refuses a family without one
    (:class:`~distoxcal.device.UnsupportedError`)."""
    device.laser(True)
    time.sleep(device.settings.mode_settle)
    device.trigger()
