"""A small client of the Foxglove WebSocket protocol.

It offers the subprotocols ``foxglove.sdk.v1`` and the classic ``foxglove.websocket.v1`` (so far the same
messages under the older name). A foxglove-sdk server, the twin's among them, speaks only ``foxglove.sdk.v1``:
it picks that one, and refuses a client that offers only ``foxglove.websocket.v1`` with HTTP 400 (the older
servers built on foxglove's ws-protocol libraries take the classic name).

What a person's Foxglove or Lichtblick does, in Python: read the server's
channels and services, subscribe to topics, call services, publish on a
client channel, get and set parameters. ``twin supervise`` and the tests use
it; nothing in it knows about the twin beyond JSON payloads.
"""

from __future__ import annotations

import json
import struct
import time
from collections import deque
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

INBOX = 20000
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class ProtocolError(Exception):
    pass


class LoginRefused(ProtocolError):
    """``/supervisor/login`` refused the control token."""


class FoxgloveClient:
    def __init__(self, url: str, *, timeout: float = 10.0, name: str = ""):
        self.url = url
        self.name = name
        # Entered by hand: the connection lives as long as this client (closed by ``close``).
        self.ws = connect(url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=timeout,
                          close_timeout=2.0).__enter__()
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}
        self.services: dict[str, dict[str, Any]] = {}
        self.statuses: list[dict[str, Any]] = []
        self.parameters: dict[str, Any] = {}
        self.time_ns: int | None = None
        self.closed = False
        self._subs: dict[int, int] = {}  # subscription id -> channel id
        self._next_sub = 1
        self._next_call = 1
        self._next_client_channel = 1
        self._replies: dict[int, Any] = {}
        self._param_replies: dict[str, list[dict[str, Any]]] = {}
        self.inbox: deque[tuple[str, int, bytes]] = deque(maxlen=INBOX)
        self._wait(lambda: self.server_info is not None, timeout, "serverInfo")

    # -- receiving --------------------------------------------------------------------
    def pump(self, timeout: float = 0.1) -> bool:
        """Read one message if one comes within ``timeout``; False when none came or the server closed."""
        if self.closed:
            return False
        try:
            msg = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        except ConnectionClosed:
            self.closed = True
            return False
        if isinstance(msg, str):
            self._text(json.loads(msg))
        else:
            self._binary(msg)
        return True

    def _text(self, m: dict[str, Any]) -> None:
        op = m.get("op")
        if op == "serverInfo":
            self.server_info = m
        elif op == "advertise":
            for ch in m["channels"]:
                self.channels[ch["id"]] = ch
        elif op == "unadvertise":
            for cid in m["channelIds"]:
                self.channels.pop(cid, None)
        elif op == "advertiseServices":
            for s in m["services"]:
                self.services[s["name"]] = s
        elif op == "status":
            self.statuses.append(m)
        elif op == "parameterValues":
            for p in m["parameters"]:
                self.parameters[p["name"]] = p.get("value")
            if m.get("id") is not None:
                self._param_replies[m["id"]] = m["parameters"]
        elif op == "serviceCallFailure":
            self._replies[m["callId"]] = ProtocolError(m.get("message", "service call failed"))

    def _binary(self, b: bytes) -> None:
        op = b[0]
        if op == 1:  # message data
            sub, ts = struct.unpack_from("<IQ", b, 1)
            ch = self._subs.get(sub)
            if ch is not None and ch in self.channels:
                self.inbox.append((self.channels[ch]["topic"], ts, b[13:]))
        elif op == 2:  # time
            (self.time_ns,) = struct.unpack_from("<Q", b, 1)
        elif op == 3:  # service call response
            _sid, call, n = struct.unpack_from("<III", b, 1)
            self._replies[call] = b[13 + n:]

    def _wait(self, cond, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not cond():
            if self.closed:
                raise ProtocolError(f"{self.url}: the server closed the connection while waiting for {what}")
            if time.monotonic() > end:
                raise ProtocolError(f"{self.url}: no {what} within {timeout:g} s")
            self.pump(0.05)

    # -- subscribing --------------------------------------------------------------------
    def topic_channel(self, topic: str, timeout: float = 10.0) -> dict[str, Any]:
        self._wait(lambda: any(c["topic"] == topic for c in self.channels.values()), timeout, f"channel {topic}")
        return next(c for c in self.channels.values() if c["topic"] == topic)

    def subscribe(self, *topics: str, timeout: float = 10.0) -> None:
        subs = []
        for topic in topics:
            ch = self.topic_channel(topic, timeout)
            sid = self._next_sub
            self._next_sub += 1
            self._subs[sid] = ch["id"]
            subs.append({"id": sid, "channelId": ch["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def next_message(self, topics: set[str] | None = None, timeout: float = 10.0) -> tuple[str, int, bytes] | None:
        """The next received message on one of ``topics`` (any subscribed topic when None); the others stay
        in ``inbox`` (the newest ``INBOX`` of them)."""
        end = time.monotonic() + timeout
        while True:
            for k, m in enumerate(self.inbox):
                if topics is None or m[0] in topics:
                    del self.inbox[k]
                    return m
            if self.closed or time.monotonic() > end:
                return None
            self.pump(0.05)

    # -- services, publishing, parameters --------------------------------------------------
    def call(self, service: str, request: dict[str, Any], timeout: float = 20.0) -> dict[str, Any]:
        self._wait(lambda: service in self.services, timeout, f"service {service}")
        sid = self.services[service]["id"]
        call = self._next_call
        self._next_call += 1
        enc = b"json"
        payload = json.dumps({**({"client": self.name} if self.name else {}), **request}).encode()
        self.ws.send(struct.pack("<BIII", 2, sid, call, len(enc)) + enc + payload)
        self._wait(lambda: call in self._replies, timeout, f"the answer of {service}")
        reply = self._replies.pop(call)
        if isinstance(reply, Exception):
            raise reply
        return json.loads(reply)

    def login(self, token: str, timeout: float = 20.0) -> dict[str, Any]:
        """Prove the control token (``/supervisor/login``): needed to steer a run served beyond loopback."""
        try:
            return self.call("/supervisor/login", {"token": token}, timeout=timeout)
        except ProtocolError as exc:
            raise LoginRefused(str(exc)) from None

    def advertise(self, topic: str, encoding: str = "json", schema_name: str = "") -> int:
        cid = self._next_client_channel
        self._next_client_channel += 1
        self.ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": cid, "topic": topic, "encoding": encoding, "schemaName": schema_name}]}))
        return cid

    def publish(self, channel_id: int, payload: bytes) -> None:
        self.ws.send(struct.pack("<BI", 1, channel_id) + payload)

    def get_parameters(self, names: list[str] | None = None, timeout: float = 10.0) -> dict[str, Any]:
        rid = f"get-{self._next_call}"
        self._next_call += 1
        self.ws.send(json.dumps({"op": "getParameters", "parameterNames": names or [], "id": rid}))
        self._wait(lambda: rid in self._param_replies, timeout, "parameterValues")
        return {p["name"]: p.get("value") for p in self._param_replies.pop(rid)}

    def set_parameters(self, values: dict[str, float], timeout: float = 20.0) -> dict[str, Any]:
        rid = f"set-{self._next_call}"
        self._next_call += 1
        self.ws.send(json.dumps({"op": "setParameters", "id": rid, "parameters": [
            {"name": k, "value": float(v), "type": "float64"} for k, v in values.items()]}))
        self._wait(lambda: rid in self._param_replies, timeout, "parameterValues")
        return {p["name"]: p.get("value") for p in self._param_replies.pop(rid)}

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self.ws.close()
            except Exception:  # noqa: BLE001 - closing a dead socket
                pass
