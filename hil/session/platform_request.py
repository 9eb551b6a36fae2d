"""The platform generator's ``platform/inject`` request for a ramp to neutral, and how to ask it.

One code path for `hil inject --stop` (hil.cli.inject) and the runner's orderly end
(hil.session.orderly_end): the same request, the same key, the same reply.
"""
from __future__ import annotations

from hil.messages.heave_hil_pb2 import InjectReply, InjectRequest
from hil.transport import keys

# Waiting out a check of the whole remaining session (~0.4 s per minute of JONSWAP) takes a while.
REPLY_TIMEOUT_S = 10.0


def stop_request(note: str, fade_s: float = 0.0, at_s: float | None = None) -> InjectRequest:
    """A ramp to neutral: over fade_s (0: the generator's STOP_FADE_S), at_s None: as soon as possible."""
    req = InjectRequest(action="stop", fade_s=fade_s, note=note)
    if at_s is not None:
        req.at_s = at_s
    return req


def ask_platform(query, session: str, req: InjectRequest) -> InjectReply | None:
    """The platform generator's answer to `req` on ``platform/inject``; None if none came.

    query(key, payload) -> the payloads of the replies (an operator's client, or the runner's node).
    """
    replies = query(keys.key(session, "platform", "inject"), req.SerializeToString())
    return InjectReply.FromString(replies[0]) if replies else None
