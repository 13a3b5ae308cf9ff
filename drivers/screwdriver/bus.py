"""Bus plumbing shared by the driver and the emulator: opening a bus, frame records, log writers.

Bus kinds (python-can interfaces):

- ``virtual``: in-process; every ``Bus`` on the same channel name sees the others' frames.
- ``udp_multicast``: across processes and containers; ``channel`` is an IPv4 multicast group
  (default ``239.74.163.2``, port 43113). python-can sets no multicast interface, so the group
  must be routable (a private network namespace with a route on ``lo``, or a docker network
  with a default route); on a network with no route for the group (a compose network with
  ``internal: true``), :func:`open_bus` joins and sends on the first non-loopback interface
  instead. Every sender receives its own frames back; driver and emulator drop their own ids.
- ``socketcan``: a real ``can0`` or a ``vcan0``.

Timestamps: the virtual bus stamps frames with wall time and udp_multicast with the receive
time, so neither carries simulated time. Driver and emulator therefore stamp every frame they
send or receive with the simulated time of the step that handled it; that stamp is what the
in-memory :class:`FrameRecord` list and the log writers get.
"""

from __future__ import annotations

import errno
import socket
import struct
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import can

from hrc_errors import UserError

BUS_KINDS = ("virtual", "udp_multicast", "socketcan")
DEFAULT_CHANNELS = {"virtual": "sd0", "udp_multicast": "239.74.163.2", "socketcan": "vcan0"}
DEFAULT_UDP_PORT = 43113

FrameDirection = Literal["tx", "rx"]  # driver -> device or back (not codec.Direction, the tool turning)


class BusConfigError(UserError, ValueError):
    """A bus that cannot be opened as configured (one line naming kind, channel and reason)."""


@dataclass(frozen=True, slots=True)
class FrameRecord:
    """One frame as seen by one node: simulated time, id, payload, ``"tx"`` or ``"rx"``."""

    t: float
    id: int
    data: bytes
    direction: FrameDirection

    @property
    def arbitration_id(self) -> int:
        """The CAN id (python-can's name for it)."""
        return self.id

    @property
    def name(self) -> str:
        """DBC message name, ``""`` for an unknown id."""
        from drivers.screwdriver.codec import message_name

        return message_name(self.id)

    @property
    def signals(self) -> dict[str, float | int]:
        """Decoded signals as plain numbers, ``{}`` for a frame the codec refuses."""
        from drivers.screwdriver.codec import signals

        return signals(self.id, self.data)


def open_bus(kind: str, channel: str | None = None, *, port: int = DEFAULT_UDP_PORT, **kwargs: Any) -> can.BusABC:
    """Open a python-can bus of one of :data:`BUS_KINDS`.

    Args:
        kind: ``virtual``, ``udp_multicast`` or ``socketcan``.
        channel: virtual channel name, multicast group, or interface name; defaults per kind.
        port: UDP port (udp_multicast only).
        **kwargs: passed to ``can.Bus``.

    Raises:
        BusConfigError: unknown kind, or the interface refused to open.
    """
    if kind not in BUS_KINDS:
        raise BusConfigError(f"bus kind {kind!r}: must be one of {', '.join(BUS_KINDS)}")
    channel = channel or DEFAULT_CHANNELS[kind]
    opts: dict[str, Any] = dict(kwargs)
    if kind == "udp_multicast":
        opts.setdefault("port", port)
        opts.setdefault("hop_limit", 1)
        opts.setdefault("fd", False)
    try:
        return can.Bus(interface=kind, channel=channel, **opts)
    except can.CanInitializationError as exc:
        if kind != "udp_multicast" or not _no_route(exc):
            raise BusConfigError(f"bus {kind}:{channel}: cannot open: {exc}") from exc
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise BusConfigError(f"bus {kind}:{channel}: cannot open: {exc}") from exc
    ifindex = _first_interface()
    if ifindex is None:
        raise BusConfigError(f"bus {kind}:{channel}: cannot open: no route for the group and no network interface")
    try:
        return _bus_on_interface(channel, ifindex, opts)
    except (can.CanError, OSError) as exc:
        raise BusConfigError(f"bus {kind}:{channel}: cannot open on interface {ifindex}: {exc}") from exc


def _no_route(exc: BaseException) -> bool:
    """python-can failed to join the group because no route leads to it (ENODEV)."""
    while exc is not None:
        if isinstance(exc, OSError) and exc.errno in (errno.ENODEV, errno.ENETUNREACH):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def _first_interface() -> int | None:
    """Index of the first network interface other than the loopback (a container's ``eth0``)."""
    for index, name in socket.if_nameindex():
        if name != "lo":
            return index
    return None


_PATCH_LOCK = threading.Lock()


def _bus_on_interface(channel: str, ifindex: int, opts: dict[str, Any]) -> can.BusABC:
    """A udp_multicast bus whose socket joins the group and sends on interface ``ifindex`` (struct ip_mreqn),
    which needs no route: python-can's own socket set-up, with the interface named."""
    from can.interfaces.udp_multicast import bus as udp

    base = udp.GeneralPurposeUdpMulticastBus

    class OnInterface(base):  # type: ignore[misc, valid-type]
        def _create_socket(self, address_family: socket.AddressFamily) -> socket.socket:
            if address_family != socket.AF_INET:
                return super()._create_socket(address_family)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, struct.pack("@I", self.hop_limit))
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
                try:
                    sock.setsockopt(socket.SOL_SOCKET, udp.SO_TIMESTAMPNS, 1)
                    self.timestamp_nanosecond = True
                except OSError:
                    self.timestamp_nanosecond = False
                sock.bind(("", self.port))
                mreqn = socket.inet_aton(self.group) + socket.inet_aton("0.0.0.0") + struct.pack("@i", ifindex)
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreqn)
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, mreqn)
                return sock
            except OSError:
                sock.close()
                raise

    with _PATCH_LOCK:
        udp.GeneralPurposeUdpMulticastBus = OnInterface
        try:
            return can.Bus(interface="udp_multicast", channel=channel, **opts)
        finally:
            udp.GeneralPurposeUdpMulticastBus = base




class _Message(can.Message):
    """A frame we send. python-can's virtual bus deep-copies every frame for every receiver, and a deep
    copy of the payload goes through copyreg (most of the cost of a virtual-bus frame); this copy makes
    the same independent message, payload included, directly."""

    __slots__ = ()

    def __deepcopy__(self, memo):  # noqa: ARG002
        m = can.Message.__copy__(self)
        m.data = bytearray(self.data)
        return m


def to_message(rec: FrameRecord, channel: str = "sd0") -> can.Message:
    """A python-can message for a record, stamped with its simulated time."""
    return _Message(
        timestamp=rec.t,
        arbitration_id=rec.id,
        is_extended_id=False,
        data=rec.data,
        is_rx=rec.direction == "rx",
        channel=channel,
    )


class AttachedLog:
    """A log writer attached to a node's listeners; ``close()`` detaches, flushes and closes it."""

    def __init__(self, writer: can.Listener, listeners: list[can.Listener]) -> None:
        self.writer = writer
        self._listeners = listeners
        listeners.append(writer)

    def close(self) -> None:
        if self.writer in self._listeners:
            self._listeners.remove(self.writer)
            self.writer.stop()


def frame_logger(path: str | Path) -> can.Listener:
    """A python-can writer for ``path``: ``.log`` = candump -L format, ``.asc`` = Vector ASC, ``.blf`` ...

    Pass it in ``listeners=`` of the driver or the emulator; both call it with one message per
    frame, stamped with simulated time. ``cantools decode screwdriver.dbc < file.log`` reads the
    ``.log`` output. Call ``stop()`` to flush and close.
    """
    return can.Logger(str(path))


class FrameEndpoint:
    """What the driver and the device share: send frames on ``self.bus``, keep them in ``self.frames``
    and hand them to ``self.listeners`` (log writers), stamped with the caller's time.

    Expects ``bus``, ``channel_name``, ``record_frames``, ``frames`` and ``listeners`` attributes.
    """

    bus: can.BusABC
    channel_name: str
    record_frames: bool
    frames: list[FrameRecord]
    listeners: list[can.Listener]

    def _send_frame(self, frame_id: int, data: bytes, t: float) -> bool:
        """Send one frame at time ``t``; False when the bus refused it (counted by the caller)."""
        rec = FrameRecord(t, frame_id, data, "tx")
        msg = to_message(rec, self.channel_name)
        try:
            self.bus.send(msg)
        except can.CanError:
            return False
        self._record(rec, msg)
        return True

    def _record(self, rec: FrameRecord, msg: can.Message | None = None) -> None:
        if self.record_frames:
            self.frames.append(rec)
        if self.listeners:
            msg = msg or to_message(rec, self.channel_name)
            for listener in self.listeners:
                listener(msg)
