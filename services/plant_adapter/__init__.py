"""The plant adapter: the last line before the actuators, with one of two backends.

`python -m services.plant_adapter --backend sim|mavlink ...` (`__main__`): the simulated rig in this
process (`simulated`), or the rig over MAVLink 2 (`mavlink`). Both take the controller's commands
through the same arm state machine and per-period command rule (hil.safety).
"""
