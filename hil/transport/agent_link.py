"""The Zenoh side of host agents: the agent's link (`AgentLink`) and the operator's (`AgentClient`).

Keys (outside every session, since an agent outlives sessions)::

    hil/@agent/<host>            liveliness token: the agent of <host> is up
    hil/@agent/<host>/request    queryable: a JSON request -> a JSON reply (hil.launch.protocol)
    hil/@agent/<host>/events     publish: JSON process events (started, exited, restarted, stopped)

Under the secure profile only the operator role may query ``hil/@agent/**`` (deploy/zenoh).
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh

from hil.transport.config import ZenohEndpoints, make_zenoh_config
from hil.transport.keys import check_chunk

AGENT_PREFIX = "hil/@agent"


def agent_key(host: str) -> str:
    return f"{AGENT_PREFIX}/{check_chunk('host', host)}"


def host_of_agent_key(key: str) -> str:
    return key[len(AGENT_PREFIX) + 1:].split("/", 1)[0]


class AgentLink:
    """An agent's attachment: its token, its request queryable, its event publisher."""

    def __init__(self, host: str, endpoints: ZenohEndpoints, handle: Callable[[bytes], bytes], *,
                 lease_ms: int | None = None):
        self.host = host
        self.endpoints = endpoints
        self._handle = handle
        self._lease_ms = lease_ms
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []

    def open(self) -> AgentLink:
        self._session = zenoh.open(make_zenoh_config(self.endpoints, lease_ms=self._lease_ms))
        base = agent_key(self.host)

        def on_query(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            query.reply(query.key_expr, self._handle(payload))

        self._events = self._session.declare_publisher(f"{base}/events")
        self._declared.append(self._session.declare_queryable(f"{base}/request", on_query))
        self._declared.append(self._session.liveliness().declare_token(base))  # last: up means it answers
        return self

    def publish_event(self, payload: bytes) -> None:
        if self._session is not None:
            self._events.put(payload)

    def close(self) -> None:
        if self._session is not None:
            self._declared.clear()
            self._session.close()
            self._session = None


class AgentClient:
    """The operator's view of agents, over an open Zenoh session (a runner's node, or its own)."""

    def __init__(self, session: zenoh.Session):
        self._session = session
        self._declared: list[Any] = []

    @classmethod
    def open(cls, endpoints: ZenohEndpoints) -> AgentClient:
        client = cls(zenoh.open(make_zenoh_config(endpoints)))
        client._owned = True
        return client

    def close(self) -> None:
        self._declared.clear()
        if getattr(self, "_owned", False):
            self._session.close()

    def alive(self, timeout_s: float) -> set[str]:
        """Hosts whose agent token is present."""
        return {host_of_agent_key(str(r.ok.key_expr))
                for r in self._session.liveliness().get(f"{AGENT_PREFIX}/*", timeout=timeout_s) if r.ok is not None}

    def request(self, host: str, payload: bytes, timeout_s: float) -> bytes | None:
        """The agent's reply, or None if it did not answer within `timeout_s`."""
        for reply in self._session.get(f"{agent_key(host)}/request", payload=payload, timeout=timeout_s):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
        return None

    def watch_tokens(self, callback: Callable[[str, bool], None]) -> None:
        """callback(host, alive) whenever an agent's token comes or goes (a killed agent's goes with its lease)."""

        def on_sample(sample: zenoh.Sample) -> None:
            callback(host_of_agent_key(str(sample.key_expr)), sample.kind == zenoh.SampleKind.PUT)

        self._declared.append(self._session.liveliness().declare_subscriber(f"{AGENT_PREFIX}/*", on_sample))

    def subscribe_events(self, callback: Callable[[str, bytes], None]) -> None:
        """callback(host, payload) for every agent's process events."""

        def on_sample(sample: zenoh.Sample) -> None:
            callback(host_of_agent_key(str(sample.key_expr)), sample.payload.to_bytes())

        self._declared.append(self._session.declare_subscriber(f"{AGENT_PREFIX}/*/events", on_sample))
