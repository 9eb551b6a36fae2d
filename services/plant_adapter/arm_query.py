"""The plant adapter's arm queryable (`plant/arm`), the same for the simulated and the MAVLink backend:
decode the operator's request, queue it for the next period if `accept_operator_request` allows, reply."""
from __future__ import annotations

from google.protobuf.message import DecodeError

from hil.messages.heave_hil_pb2 import ArmReply, ArmRequest
from hil.safety import state_machine as safety


def answer_arm_request(payload: bytes, controller_alive: bool, arm_state: safety.ArmState,
                       queue: list[safety.OperatorRequest], applied_at: str) -> bytes:
    """The ArmReply for one request; an accepted one is appended to `queue` (call under the adapter's lock).

    applied_at: when the queued request takes effect, for the reply ("the next plant period").
    """
    try:
        request = ArmRequest.FromString(payload)
    except DecodeError as exc:  # a payload of another schema: refused with why, nothing queued
        return ArmReply(accepted=False, arm_state=str(arm_state),
                        detail=f"not a heave_hil.ArmRequest: {exc}").SerializeToString()
    action, refusal = safety.accept_operator_request(request.action, controller_alive)
    if action is not None:
        queue.append(action)
    return ArmReply(accepted=action is not None, arm_state=str(arm_state),
                    detail=refusal or f"{action} queued for {applied_at}").SerializeToString()


def answer_query(query, adapter, applied_at: str) -> None:
    """Reply to a Zenoh query on `plant/arm` for an adapter (its lock, controller_alive, safety, operator)."""
    payload = query.payload.to_bytes() if query.payload is not None else b""
    with adapter.lock:
        reply = answer_arm_request(payload, adapter.controller_alive, adapter.safety.arm, adapter.operator, applied_at)
    query.reply(query.key_expr, reply)
