"""`python -m services.rig_emulator`: the rig behind MAVLink as a process of its own (hil.cli.rig_emulator)."""
import sys

from hil.cli.rig_emulator import standalone

if __name__ == "__main__":
    sys.exit(standalone("services.rig_emulator"))
