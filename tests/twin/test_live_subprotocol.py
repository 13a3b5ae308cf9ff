"""The live server's WebSocket subprotocol: ``foxglove.sdk.v1`` only, as upstream foxglove-sdk's server.

A client that offers only the classic ``foxglove.websocket.v1`` is refused with HTTP 400, on loopback (the SDK's
server itself) and on a shared address (``twin.live.proxy`` relays the handshake with the offered subprotocols,
so the SDK's refusal comes back). One that offers ``foxglove.sdk.v1``, alone or beside the classic one, gets 101.
Raw handshakes over a socket: no WebSocket library picks or hides anything.
"""

from __future__ import annotations

import base64
import os
import socket

import pytest

from twin.live import LiveOptions, Supervision
from twin.live.client import FoxgloveClient
from twin.live.server import LiveServer

SDK = "foxglove.sdk.v1"
CLASSIC = "foxglove.websocket.v1"


def _handshake(port: int, subprotocols: list[str]) -> tuple[int, dict[str, str]]:
    """(HTTP status, headers in lower case) of a WebSocket upgrade request offering ``subprotocols``."""
    key = base64.b64encode(os.urandom(16)).decode()
    request = (f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Protocol: {', '.join(subprotocols)}\r\n\r\n")
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(request.encode())
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(4096)
            if not chunk:
                break
            data += chunk
    head = data.split(b"\r\n\r\n", 1)[0].decode("latin-1").split("\r\n")
    status = int(head[0].split(" ")[1])
    headers = {}
    for line in head[1:]:
        name, _, value = line.partition(":")
        headers[name.strip().lower()] = value.strip()
    return status, headers


@pytest.fixture(params=["127.0.0.1", "0.0.0.0"], ids=["loopback", "shared"])
def live_port(request):
    server = LiveServer(Supervision(LiveOptions(bind=request.param, port=0)), host=request.param, port=0,
                        name="subprotocol-test")
    try:
        yield server.port
    finally:
        server.stop()


def test_the_classic_subprotocol_alone_is_refused_with_400(live_port) -> None:
    status, headers = _handshake(live_port, [CLASSIC])
    assert status == 400, headers


@pytest.mark.parametrize("offered", [[SDK], [SDK, CLASSIC], [CLASSIC, SDK]], ids=["sdk", "sdk-first", "sdk-second"])
def test_the_sdk_subprotocol_is_accepted(live_port, offered) -> None:
    status, headers = _handshake(live_port, offered)
    assert status == 101, headers
    assert headers["sec-websocket-protocol"] == SDK


def test_the_project_client_gets_the_sdk_subprotocol(live_port) -> None:
    c = FoxgloveClient(f"ws://127.0.0.1:{live_port}")
    try:
        assert c.ws.subprotocol == SDK
        assert c.server_info["name"] == "subprotocol-test"
    finally:
        c.close()
