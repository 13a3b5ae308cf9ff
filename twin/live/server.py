"""The live server: the running twin over the Foxglove WebSocket protocol (foxglove-sdk).

Every message the MCAP sink writes goes out on a channel of the same topic,
encoding and schema, with the same bytes and the simulated log time, so
Foxglove or Lichtblick shows the live run with the layout shipped for the
recording (``twin/assets/foxglove_layout.json``). On top:

- services ``/supervisor/approve``, ``/supervisor/veto``, ``/supervisor/reassign``,
  ``/supervisor/pause``, ``/supervisor/resume``, ``/supervisor/hazard`` and
  ``/supervisor/param``: a JSON request (``{"round": 3, "task": "s1",
  "worker": "human", "for_s": 2.0, "name": "SR1", "value": 0.2, "client":
  "a name"}``, fields as the command needs), a JSON answer ``{"ok", "detail",
  "seq", "t_s"}``;
- the same commands on the client-publish topic ``/supervisor/command``
  (``{"op": "veto", ...}``) for clients without services (Foxglove's Publish
  panel); the answer comes back as a status message;
- the SSM values ``T_r``, ``T_s``, ``C``, ``Z``, ``SR1``, ``SR2`` as
  parameters (Foxglove's Parameters panel), range-checked;
- ``/supervisor/pending`` (live only, not in the MCAP): the decision waiting
  for a verdict, re-sent every 0.25 s while it waits;
- ``/supervisor/whatif`` (``{"round": 3, "alternatives": [[{"task": "s1", "worker": "robot"}], []],
  "horizon_s": 30}``; no alternatives: the decision as proposed and each assignment left out): every
  alternative for the pending decision rolled forward in a fork of the run, recording off; the answer has
  ``branches``, each with its ``assignments``, ``makespan_to_go_s``, ``protective_stops``, ``time_in_stop_s``,
  ``violations``, ``tasks_done`` and ``finished``. The run waits while the supervisor asks;
- ``/supervisor/login`` (``{"token": "..."}``): beyond loopback, a client steers only after it proved the
  run's control token (``twin.live.access``). Until then its service calls fail (``serviceCallFailure``), its
  parameter writes keep the old values and its client publish is ignored, each with a status message and a
  refused record on ``/supervisor``. Served beyond loopback, the foxglove-sdk server listens on a loopback port
  and ``twin.live.proxy`` takes the shared address, so the server learns each client's address.
"""

from __future__ import annotations

import json
from typing import Any

import foxglove
from foxglove import Channel, Context, Schema
from foxglove.websocket import (
    Capability,
    Client,
    ClientChannel,
    MessageSchema,
    Parameter,
    ServerListener,
    Service,
    ServiceRequest,
    ServiceSchema,
    StatusLevel,
)
from mcap_protobuf.schema import build_file_descriptor_set

from twin.core.recorder.mcap_sink import JSON_SCHEMAS, PROTOBUF_TOPICS
from twin.live.access import LOOPBACK, SHARED, TOKEN, Access, is_loopback, normal_address
from twin.live.params import PARAMS
from twin.live.session import OPS, Supervision

SERVICE_OPS = ("approve", "veto", "reassign", "pause", "resume", "hazard", "param")
COMMAND_TOPIC = "/supervisor/command"
PENDING_TOPIC = "/supervisor/pending"
LOGIN_SERVICE = "/supervisor/login"
PEER_PREFIX = "hrc-twin/peer "  # a getParameters name from twin.live.proxy: "<prefix><key> <serial> <port> <address>"
REQUEST_SCHEMA = {"type": "object", "properties": {
    "round": {"type": "integer"}, "task": {"type": "string"}, "worker": {"type": "string", "enum": ["human", "robot"]},
    "for_s": {"type": "number"}, "name": {"type": "string", "enum": list(PARAMS)}, "value": {"type": "number"},
    "client": {"type": "string"}}}
LOGIN_SCHEMA = {"type": "object", "properties": {"token": {"type": "string"}, "client": {"type": "string"}},
                "required": ["token"]}
RESPONSE_SCHEMA = {"type": "object", "properties": {
    "ok": {"type": "boolean"}, "detail": {"type": "string"}, "seq": {"type": "integer"}, "t_s": {"type": "number"}}}
PENDING_SCHEMA = {"type": "object", "properties": {"round": {"type": "integer"}, "t_s": {"type": "number"},
                                                   "assignments": {"type": "array"}}}
REPLY_TIMEOUT_S = 15.0
WHATIF_SERVICE = "/supervisor/whatif"
WHATIF_TIMEOUT_S = 300.0  # branches rolled to the end of a long product take a while
_ASSIGNMENT = {"type": "object", "properties": {"task": {"type": "string"},
                                                "worker": {"type": "string", "enum": ["human", "robot"]}}}
WHATIF_SCHEMA = {"type": "object", "properties": {
    "round": {"type": "integer"}, "horizon_s": {"type": "number"}, "client": {"type": "string"},
    "alternatives": {"type": "array", "items": {"type": "array", "items": _ASSIGNMENT}}}}
WHATIF_RESPONSE_SCHEMA = {"type": "object", "properties": {
    **RESPONSE_SCHEMA["properties"], "branches": {"type": "array", "items": {"type": "object", "properties": {
        "assignments": {"type": "array", "items": _ASSIGNMENT}, "makespan_to_go_s": {"type": "number"},
        "protective_stops": {"type": "integer"}, "time_in_stop_s": {"type": "number"},
        "violations": {"type": "integer"}, "tasks_done": {"type": "integer"}, "finished": {"type": "boolean"},
        "end": {"type": "string"}}}}, "horizon_s": {"type": ["number", "null"]}}}


def mcap_schemas() -> dict[str, tuple[str, Schema]]:
    """topic -> (message encoding, schema): exactly what ``McapSink`` registers in the MCAP."""
    out: dict[str, tuple[str, Schema]] = {}
    for topic, cls in PROTOBUF_TOPICS:
        out[topic] = ("protobuf", Schema(name=cls.DESCRIPTOR.full_name, encoding="protobuf",
                                         data=build_file_descriptor_set(cls).SerializeToString()))
    for topic, schema in JSON_SCHEMAS.items():
        out[topic] = ("json", Schema(name=topic.strip("/").replace("/", "."), encoding="jsonschema",
                                     data=json.dumps(schema).encode()))
    return out


def _json_schema(name: str, obj: dict[str, Any]) -> MessageSchema:
    return MessageSchema(encoding="json", schema=Schema(name=name, encoding="jsonschema", data=json.dumps(obj).encode()))


class Refused(Exception):
    """A request the client may not make (read-only beyond loopback, a failed login): the service call fails."""


class LiveServer(ServerListener):
    def __init__(self, session: Supervision, *, host: str, port: int, name: str, token: str | None = None):
        self.session = session
        self.shared = not is_loopback(host)
        self.access = Access(token, loopback_address=_loopback_address(host))
        self.ctx = Context()
        self.channels: dict[str, Channel] = {}
        for topic, (encoding, schema) in mcap_schemas().items():
            self.channels[topic] = Channel(topic, schema=schema, message_encoding=encoding, context=self.ctx)
        self.pending = Channel(PENDING_TOPIC, schema=Schema(name="supervisor.pending", encoding="jsonschema",
                                                            data=json.dumps(PENDING_SCHEMA).encode()),
                               message_encoding="json", context=self.ctx)
        schema = ServiceSchema(name="hrc_twin.SupervisorCommand", request=_json_schema("supervisor.request", REQUEST_SCHEMA),
                               response=_json_schema("supervisor.response", RESPONSE_SCHEMA))
        services = [Service(f"/supervisor/{op}", schema=schema, handler=self._service(op)) for op in SERVICE_OPS]
        services.append(Service(WHATIF_SERVICE, handler=self._service("whatif", WHATIF_TIMEOUT_S), schema=ServiceSchema(
            name="hrc_twin.SupervisorWhatIf", request=_json_schema("supervisor.whatif", WHATIF_SCHEMA),
            response=_json_schema("supervisor.whatif_response", WHATIF_RESPONSE_SCHEMA))))
        services.append(Service(LOGIN_SERVICE, handler=self._login_service, schema=ServiceSchema(
            name="hrc_twin.SupervisorLogin", request=_json_schema("supervisor.login", LOGIN_SCHEMA),
            response=_json_schema("supervisor.response", RESPONSE_SCHEMA))))
        self._client_topics: dict[tuple[int, int], str] = {}
        self._last_time_ns = -1
        # Shared: the SDK's server on a free loopback port, the shared address taken by the proxy (module doc).
        self.server = foxglove.start_server(
            name=name, host="127.0.0.1" if self.shared else host, port=0 if self.shared else port, context=self.ctx,
            server_listener=self,
            capabilities=[Capability.ClientPublish, Capability.Parameters, Capability.Services, Capability.Time],
            supported_encodings=["json"], services=services, session_id=name,
        )
        self.proxy = None
        if self.shared:
            from twin.live.proxy import ShareProxy

            try:
                self.proxy = ShareProxy(host, port, self.server.port, register_name=self._peer_name,
                                        closed=self.access.closed)
            except BaseException:
                self.server.stop()
                raise
        session.server = self
        session.publish = self.publish

    @property
    def port(self) -> int:
        return self.proxy.port if self.proxy is not None else self.server.port

    # -- out ------------------------------------------------------------------------------
    def mirror(self, topic: str, log_time_ns: int, data: bytes) -> None:
        ch = self.channels.get(topic)
        if ch is not None:
            ch.log(data, log_time=log_time_ns)
        if topic == "/kpi" and log_time_ns > self._last_time_ns:
            self._last_time_ns = log_time_ns
            self.server.broadcast_time(log_time_ns)

    def publish(self, topic: str, payload: dict[str, Any]) -> None:
        if topic == PENDING_TOPIC:
            self.pending.log(json.dumps(payload, sort_keys=True).encode(), log_time=int(round(payload["t_s"] * 1e9)))

    def stop(self) -> None:
        if self.proxy is not None:
            self.proxy.stop()
        self.server.stop()

    # -- in ---------------------------------------------------------------------------------
    def _ask(self, op: str, args: dict[str, Any], client_id: int, *, denied: str | None = None,
             origin: str | None = None, timeout: float = REPLY_TIMEOUT_S) -> dict[str, Any]:
        peer = self.access.peer(client_id)
        fut = self.session.submit(op, args, client_id, str(args.get("client", "")), address=peer.address,
                                  origin=origin or self.access.origin(client_id), port=peer.port, denied=denied)
        try:
            return fut.result(timeout=timeout)
        except TimeoutError:
            return {"ok": False, "detail": "the twin did not answer in time"}

    def _read_only(self, client_id: int) -> str | None:
        """Why this client may not steer (None: it may)."""
        if self.access.origin(client_id) != SHARED:
            return None
        addr = self.access.peer(client_id).address
        how = (f"call {LOGIN_SERVICE} with the control token first" if self.access.token is not None
               else "the run takes no control token (twin run --control-token)")
        return f"read-only beyond loopback (client {addr}): {how}"

    def _service(self, op: str, timeout: float = REPLY_TIMEOUT_S):
        def handler(req: ServiceRequest) -> bytes:
            args = _request(req)
            why = self._read_only(req.client_id)
            if why is not None:
                reply = self._ask(op, args, req.client_id, denied=why)
                raise Refused(f"{req.service_name}: {reply['detail']}")
            return json.dumps(self._ask(op, args, req.client_id, timeout=timeout), sort_keys=True).encode()

        return handler

    def _login(self, args: dict[str, Any], client_id: int) -> tuple[bool, dict[str, Any]]:
        """Check a login and record it (beyond loopback); the token never goes further than ``Access.login``."""
        origin = self.access.origin(client_id)
        if origin != SHARED:
            return True, {"ok": True, "detail": "on loopback: control without a token" if origin == LOOPBACK
                          else "control already granted with the token"}
        granted, detail = self.access.login(client_id, args.get("token"))
        rest = {k: v for k, v in args.items() if k == "client"}
        reply = self._ask("login", rest, client_id, denied=None if granted else detail,
                          origin=TOKEN if granted else SHARED)
        return granted, {**reply, "detail": detail}

    def _login_service(self, req: ServiceRequest) -> bytes:
        granted, reply = self._login(_request(req), req.client_id)
        if not granted:
            raise Refused(f"{LOGIN_SERVICE}: {reply['detail']}")
        return json.dumps(reply, sort_keys=True).encode()

    def _peer_name(self, serial: int, address: str, port: int) -> str:
        return f"{PEER_PREFIX}{self.access.key} {serial} {port} {address}"

    # ServerListener
    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self._client_topics[(client.id, channel.id)] = channel.topic

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self._client_topics.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        if self._client_topics.get((client.id, client_channel_id)) != COMMAND_TOPIC:
            return
        try:
            args = json.loads(data)
            op = str(args.pop("op"))
        except (json.JSONDecodeError, KeyError, AttributeError, TypeError):
            self.server.publish_status(f"{COMMAND_TOPIC}: expected a JSON object with an 'op'", StatusLevel.Warning)
            return
        if op == "login":
            _granted, reply = self._login(args, client.id)
        else:
            why = self._read_only(client.id)
            reply = self._ask(op, args, client.id, denied=why)
            if why is not None:
                op = op if op in OPS else "?"
        level = StatusLevel.Info if reply.get("ok") else StatusLevel.Warning
        self.server.publish_status(f"{op}: {'accepted' if reply.get('ok') else 'refused: ' + reply['detail']}", level)

    def on_get_parameters(self, client: Client, param_names: list[str], request_id: str | None = None) -> list[Parameter]:
        if len(param_names) == 1 and param_names[0].startswith(PEER_PREFIX):
            self._register(client.id, param_names[0][len(PEER_PREFIX):])
            return []
        values = self.session.parameters()
        return [Parameter(k, value=float(v)) for k, v in values.items() if not param_names or k in param_names]

    def on_set_parameters(self, client: Client, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        why = self._read_only(client.id)
        for p in parameters:
            reply = self._ask("param", {"name": p.name, "value": p.get_value()}, client.id, denied=why)
            if why is not None:
                self.server.publish_status(f"param: refused: {reply['detail']}", StatusLevel.Warning)
        values = self.session.parameters()
        return [Parameter(k, value=float(v)) for k, v in values.items()]

    def _register(self, client_id: int, text: str) -> None:
        try:
            key, serial, port, address = text.split(" ", 3)
            self.access.register(client_id, key, int(serial), address, int(port))
        except ValueError:
            pass


def _request(req: ServiceRequest) -> dict[str, Any]:
    try:
        args = json.loads(req.payload or b"{}")
    except json.JSONDecodeError as exc:
        raise ValueError(f"{req.service_name}: the request is not JSON ({exc})") from None
    if not isinstance(args, dict):
        raise ValueError(f"{req.service_name}: the request must be a JSON object")
    return args


def _loopback_address(host: str) -> str:
    """The address recorded for a client of a loopback-bound server (which sees only loopback clients)."""
    h = normal_address(host)
    return h if is_loopback(h) and h.lower() != "localhost" else "127.0.0.1"
