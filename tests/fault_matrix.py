"""The fault matrix: what each fault of each service does, in lockstep and in real time (no tests here).

Every row names the test that shows it (`proof`, "module::test[id]"); `tools/fault_table.py` renders
the rows as docs/faults.md, and test_fault_matrix.py checks the page is this table and that every
proof exists, so the page cannot say what no test shows. A row whose proof is empty is stated as not
yet shown. The tests of the matrix's own rows (test_fault_matrix.py) write what they measured to
$HIL_FAULT_RESULTS when it is set; the renderer adds those numbers in a table of their own.
"""
from __future__ import annotations

from dataclasses import dataclass

SERVICES = ("router", "recorder", "platform", "target", "controller", "plant", "agent")
MODES = ("real-time", "lockstep")
FAULTS = ("kill -9", "SIGSTOP 2 s", "restart")
FAULT_IDS = {"kill -9": "kill", "SIGSTOP 2 s": "stop", "restart": "restart"}
STOP_S = 2.0  # the SIGSTOP's length
LOCKSTEP_TICK_TIMEOUT_S = 4.0  # the lockstep stop rows: a stop shorter than the tick timeout (default 2 s)
HERE = "test_fault_matrix.py::test_fault"


@dataclass(frozen=True)
class Row:
    service: str
    mode: str
    fault: str
    plant: str  # what the plant does, and how soon it is safe
    recording: str  # what the file keeps
    operator: str  # what the operator is told
    rearm: str  # whether (and how) the session can go on
    proof: str = ""  # the test that shows it; "" = not yet shown

    @property
    def id(self) -> str:
        return f"{self.mode}-{self.service}-{FAULT_IDS[self.fault]}"


def _row(service, mode, fault, plant, recording, operator, rearm, proof=None) -> Row:
    return Row(service, mode, fault, plant, recording, operator, rearm,
               proof if proof is not None else f"{HERE}[{mode}-{service}-{FAULT_IDS[fault]}]")


RT, LS = "real-time", "lockstep"
KILL, STOP, RESTART = FAULTS
GAPLESS = "every stream seq-gapless, nothing stated lost"
PAUSED = ("pauses with the session (no tick runs without all its inputs: nothing moves); the result is "
          "bit for bit the undisturbed run's")
OPERATOR_ONLY = ("never restarted by an agent, whatever the manifest asks (an actuator: an operator decides)")

UP = "test_fault_matrix.py::test_up_fault"
AGENT_ROWS = {mode: (
    _row("agent", mode, KILL,
         "unaffected: runs to the end (no agent is on the loop's path)",
         "torn: nobody can stop the recorder (readable up to its last flush; `hil recover`)",
         "`agent of host h1 gone (the agent, or its link): its services run on unsupervised` at once; at the end, "
         "after 10 s for an agent to be back, `FAILED: <service> on host h1 not stopped`, one per service, exit 1 "
         "(they run on, orphaned: stop them by hand, or start the agent again: it adopts them)",
         "not needed",
         f"{UP}[{mode}-agent-kill]"),
    _row("agent", mode, STOP,
         "unaffected",
         "closed cleanly (the agent stops its services at the end)",
         "`agent of host h1 gone` when its lease (1 s) runs out, `agent of host h1 back` after; exit 0",
         "not needed",
         f"{UP}[{mode}-agent-stop]"),
) for mode in MODES}

ROWS: tuple[Row, ...] = (
    # --- real time -------------------------------------------------------------------------------------
    _row("router", RT, KILL,
         "the loop's own link is peer to peer and runs on, but the platform's states and the recording are gone: "
         "the runner stops the session at once",
         "closed cleanly, ends at the router's death",
         "`FAILED: router exited with -9`, exit 1 within a second",
         "no: a new session"),
    _row("router", RT, STOP,
         "stays ARMED: measurement and command go peer to peer, not through the router; the platform's states "
         "do, so the plant holds the last one for the pause (with `--loop-link router`: SAFE by the deadman, "
         "stale_command 3-4 periods after the last command)",
         GAPLESS + " (the senders' caches fill the pause)",
         "info events: the hold begins, and ends (`held for N periods`); exit 0",
         "not needed"),
    _row("recorder", RT, KILL,
         "an orderly end (recording.on_failure = \"stop\", the default): the platform ramps to neutral with the "
         "adapter ARMED, then DISARMED, never SAFE (\"continue\": runs on unrecorded)",
         "torn at its last flush; `hil recover` keeps all but its last 0.1 s "
         "(test_faults.py::test_kill_9_of_a_service_leaves_a_recording_that_shows_it[recorder])",
         "each step in a line; `FAILED: recording failed: recorder exited with -9`, exit 1",
         "no: the session ends"),
    _row("recorder", RT, STOP,
         "unaffected: stays ARMED",
         GAPLESS + " (the router holds what the recorder has not read)",
         "nothing to tell: exit 0",
         "not needed"),
    _row("platform", RT, KILL,
         "holds the last platform state and stays ARMED (the crane compensates a still base)",
         "closed cleanly; the platform's streams end at the kill",
         "liveliness_lost, the hold (info event); `FAILED: platform exited with -9`, exit 1",
         "not needed; the generator is restarted by the operator only",
         "test_faults.py::test_kill_9_of_a_service_leaves_a_recording_that_shows_it[platform]"),
    _row("platform", RT, STOP,
         "holds the last platform state for the 400 periods, stays ARMED",
         GAPLESS,
         "info events: the hold begins, and ends (`held for N periods`); exit 0",
         "not needed"),
    _row("controller", RT, KILL,
         "SAFE at once: liveliness_lost (or stale_command, whichever is seen first)",
         "closed cleanly; the controller's streams end at the kill",
         "liveliness_lost, safe_entered; `FAILED: controller exited with -9`, exit 1",
         "no: the controller is gone",
         "test_faults.py::test_kill_9_of_a_service_leaves_a_recording_that_shows_it[controller]"),
    _row("controller", RT, STOP,
         "SAFE by the deadman: stale_command 3-4 periods after the last command (its liveliness stays)",
         "closed cleanly; the controller's last command before the stop is in the file",
         "stale_command, safe_entered",
         "yes: `hil arm` after SIGCONT",
         "test_realtime.py::test_deadman_on_the_plants_clock"),
    _row("plant", RT, KILL,
         "gone with its process (a real rig's own watchdog takes over: docs/rig-interface.md)",
         "closed cleanly; plant streams seq-gapless up to the kill",
         "`FAILED: plant exited with -9`, exit 1 at once (nothing else can end the run)",
         "no: the adapter is restarted by the operator only",
         "test_faults.py::test_kill_9_of_a_service_leaves_a_recording_that_shows_it[plant]"),
    _row("plant", RT, STOP,
         "the simulated rig freezes with it; on SIGCONT it runs the late periods back to back and catches up; "
         "stays ARMED (nothing moved while frozen)",
         GAPLESS,
         "deadline_missed event (`the plant's loop stalled ... caught up`); the late periods count as missed "
         "deadlines: verdict fails, exit 1",
         "not needed"),
    *AGENT_ROWS[RT],
    # --- lockstep --------------------------------------------------------------------------------------
    _row("router", LS, KILL,
         "no tick runs without its inputs: nothing moves; the runner stops it at once",
         "closed cleanly, ends at the router's death",
         "`FAILED: router exited with -9`, exit 1 within a second",
         "no: a new session"),
    _row("router", LS, STOP, PAUSED, GAPLESS, "nothing to tell: exit 0", "not needed"),
    _row("recorder", LS, KILL,
         "DISARMED at the current tick (recording.on_failure = \"stop\"; no ramp: nothing physical moves), never SAFE",
         "torn at its last flush (readable; `hil recover` rewrites it whole)",
         "`FAILED: recording failed: recorder exited with -9`, exit 1",
         "no: the session ends"),
    _row("recorder", LS, STOP,
         "unaffected (the recorder is no participant of a tick)",
         GAPLESS,
         "nothing to tell: exit 0",
         "not needed"),
    _row("platform", LS, KILL,
         "SAFE at the tick that waits for it (lockstep_timeout after 1.5x the tick timeout; nothing moved)",
         "closed cleanly; the last tick aborted, naming the platform",
         "lockstep_timeout, safe_entered; `FAILED: platform exited with -9`, exit 1",
         "no"),
    _row("platform", LS, STOP, PAUSED, GAPLESS, "nothing to tell: exit 0", "not needed"),
    # ship to ship's second platform (`hil run ship-to-ship`: a scenario kill event at 1 s of 3 s)
    _row("target", LS, KILL,
         "stays ARMED and runs to the end: the controller stops waiting for target/state once the target's "
         "liveliness goes, its last state goes stale 3 periods later (target_stale: the tool holds the last target "
         "in W) and the ship-to-ship move ends target.stale_hold_s (0.5 s) after that (target_lost); no step",
         "closed cleanly; target/state ends at the kill, the other streams to the end",
         "target_stale, target_lost; `as planned: target exited with -9`, exit 0",
         "not needed: the crane holds; following again is a new session",
         "test_ship_to_ship.py::test_a_killed_target_generator_is_held_then_the_move_ends"),
    _row("target", LS, STOP, PAUSED, "closed cleanly; every stream to the end", "nothing to tell: exit 0",
         "not needed", "test_ship_to_ship.py::test_a_paused_target_generator_pauses_the_lockstep_session_bit_for_bit"),
    _row("target", RT, KILL, "", "", "", "", ""),
    _row("controller", LS, KILL,
         "SAFE at the next tick: liveliness_lost",
         "closed cleanly; the run's last tick aborted",
         "liveliness_lost, safe_entered; `FAILED: controller exited with -9`, exit 1",
         "no",
         "test_services_lockstep.py::test_adapter_goes_safe_when_the_controller_is_killed"),
    _row("controller", LS, STOP, PAUSED, GAPLESS, "nothing to tell: exit 0", "not needed"),
    _row("plant", LS, KILL,
         "gone with its process; nothing else advances a tick",
         "closed cleanly; plant streams seq-gapless up to the kill",
         "`FAILED: plant exited with -9`, exit 1 at once",
         "no"),
    _row("plant", LS, STOP, PAUSED, GAPLESS, "nothing to tell: exit 0", "not needed"),
    *AGENT_ROWS[LS],
    # --- restarts (agents, `hil up`) ---------------------------------------------------------------------
    *(_row(service, mode, RESTART, OPERATOR_ONLY, "-", "the agent says `exited`; `hil up` fails", "an operator's new session",
           "test_launch.py::test_restart_policy")
      for mode in MODES for service in ("platform", "plant")),
    _row("controller", RT, RESTART,
         "SAFE when it dies (liveliness_lost or stale_command); the agent starts it again (restart = \"on-failure\")",
         "closed cleanly; SAFE until the operator's arm, ARMED after",
         "`controller on h1 exited with -9; restarting`, `controller ready again`; the verdict's unplanned SAFE, exit 1",
         "yes: `hil arm` once it is ready again",
         f"{UP}[real-time-controller-restart]"),
    _row("controller", LS, RESTART,
         "SAFE at the tick: a lockstep run cannot take a participant back mid-run (the restart comes too late)",
         "closed cleanly; the run's last tick aborted",
         "`FAILED: run aborted at tick N: liveliness_lost: controller gone ...`, exit 1",
         "no: a new session",
         f"{UP}[lockstep-controller-restart]"),
    _row("recorder", RT, RESTART,
         "unaffected: stays ARMED",
         "the first file torn at its last flush; the agent's new recorder writes `<out>.restart1.mcap`, starting with "
         "what the publishers' caches still held (measured: from seq 0, or 2.7 s after the first file's end), "
         "gapless to the end",
         "`recorder restarted on h1`; `FAILED: the recording is split ...` naming the files, exit 1",
         "not needed",
         f"{UP}[real-time-recorder-restart]"),
    _row("router", RT, RESTART,
         "SAFE (liveliness_lost: every token goes with the router); every service reconnects by itself",
         GAPLESS + " (the publishers' caches fill the outage)",
         "`<service> readiness token gone`, then `ready again` for each; the verdict's unplanned SAFE, exit 1",
         "yes: `hil arm` once they are ready again",
         f"{UP}[real-time-router-restart]"),
    _row("agent", RT, RESTART,
         "unaffected: runs to the end",
         "closed cleanly: the new agent adopts the recorder (from its state file) and stops it at the end",
         "`agent of host h1 gone`, `<service> adopted by the new agent of h1` for each service, `agent of host h1 "
         "back`; at the end `stopped <service> on h1 (adopted: exit code unknown)`, exit 0",
         "not needed",
         f"{UP}[real-time-agent-restart]"),
    _row("router", LS, RESTART,
         "SAFE at the tick (liveliness_lost); every service reconnects, but the tick in flight is lost with the "
         "router, so the run cannot go on",
         "closed cleanly; ends at the router's death",
         "`ready again` for each, then lockstep timeout alarms; `FAILED: lockstep timeout alarm ...`, exit 1",
         "no: a new session",
         f"{UP}[lockstep-router-restart]"),
    _row("recorder", LS, RESTART,
         "unaffected: the run does not wait for a recorder",
         "the first file torn; `<out>.restart1.mcap` holds what the caches still held and what came after it "
         "was ready, gapless (measured: 372 and 384 of 4000 plant states: a lockstep run outruns a new recorder)",
         "`recorder restarted on h1`; `FAILED: the recording is split ...`, exit 1",
         "not needed",
         f"{UP}[lockstep-recorder-restart]"),
    _row("agent", LS, RESTART,
         "unaffected: runs to the end",
         "closed cleanly: the new agent adopts the recorder (from its state file) and stops it at the end",
         "`agent of host h1 gone`, `<service> adopted by the new agent of h1` for each service, `agent of host h1 "
         "back`; at the end `stopped <service> on h1 (adopted: exit code unknown)`, exit 0",
         "not needed",
         f"{UP}[lockstep-agent-restart]"),
)

STOP_NOTE = (f"The lockstep SIGSTOP rows run with a tick timeout of {LOCKSTEP_TICK_TIMEOUT_S:g} s: a stop longer "
             "than a participant's timeout (default 2 s) ends the run with a lockstep_timeout alarm naming it "
             "(test_services_lockstep.py::test_stalled_controller_ends_the_run_with_a_timeout_alarm).")


def by_id() -> dict[str, Row]:
    return {row.id: row for row in ROWS}


# Rows `./dev faults` shows and `./dev test` leaves out (the `matrix` marker), to keep the suite within its
# minutes: real-time sessions take turns, ~10 s each, and these paths are shown in lockstep or elsewhere too.
FAULTS_ONLY = frozenset({"real-time-router-kill", "real-time-recorder-kill", "real-time-recorder-stop",
                         "real-time-platform-stop"})


def in_suite(row: Row) -> bool:
    return row.id not in FAULTS_ONLY and not row.proof.startswith(UP)


def matrix_rows() -> list[Row]:
    """The rows test_fault_matrix.py shows itself."""
    return [row for row in ROWS if row.proof.startswith(HERE + "[")]


def markdown() -> str:
    """The table as docs/faults.md shows it."""
    lines = ["| service | mode | fault | the plant | the recording | the operator is told | re-arm | shown by |",
             "|---|---|---|---|---|---|---|---|"]
    order = {s: i for i, s in enumerate(SERVICES)}
    for row in sorted(ROWS, key=lambda r: (FAULTS.index(r.fault), order[r.service], MODES.index(r.mode))):
        proof = (f"`{row.proof}`" + ("" if in_suite(row) else " (`./dev faults`)")) if row.proof else "**not yet shown**"
        lines.append(f"| {row.service} | {row.mode} | {row.fault} | {row.plant} | {row.recording} | {row.operator} "
                     f"| {row.rearm} | {proof} |")
    return "\n".join(lines) + "\n"


def measured_markdown(measured: dict[str, str]) -> str:
    """What the matrix's own tests measured in one run (row id -> a line of numbers)."""
    lines = ["| row | measured |", "|---|---|"]
    lines += [f"| {row_id} | {measured[row_id]} |" for row_id in sorted(measured)]
    return "\n".join(lines) + "\n"
