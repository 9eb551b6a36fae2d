"""Which time modes may drive hardware: real time only (a rig cannot wait for a session clock)."""
from __future__ import annotations

TIME_MODE = "real-time"


class HardwareTimeModeError(ValueError):
    """A hardware backend asked to run in a time mode other than real time."""


def check_time_mode(time_mode: str) -> None:
    if time_mode != TIME_MODE:
        raise HardwareTimeModeError(
            f"--time-mode {time_mode} refused with --backend mavlink: the rig is hardware and runs on the wall clock; "
            "it cannot wait for a lockstep session clock (a lockstep tick waits for every participant, a hydraulic "
            "crane and a Stewart platform do not). Run the session with --time-mode real-time, or use --backend sim "
            "for lockstep.")
