"""The plant adapter's arm queryable (`plant/arm`), the same for the simulated and the MAVLink backend:
decode the operator's request, queue it for the next period if `accept_operator_request` allows, reply."""
from __future__ import annotations

from hil.messages.heave_hil_pb2 import ArmReply, ArmRequest
from hil.safety import state_machine as safety


def answer_arm_request(payload: bytes, controller_alive: bool, arm_state: safety.ArmState,
                       queue: list[safety.OperatorRequest], applied_at: str) -> bytes:
    """The ArmReply for one request; an accepted one is appended to `queue` (call under the adapter's lock).

    applied_at: when the queued request takes effect, for the reply ("the next plant period").
    """
    request = ArmRequest.FromString(payload)
    action, refusal = safety.accept_operator_request(request.action, controller_alive)
    if action is not None:
        queue.append(action)
    return ArmReply(accepted=action is not None, arm_state=str(arm_state),
                    detail=refusal or f"{action} queued for {applied_at}").SerializeToString()
