"""The MAVLink link: a transport, the MAVLink 2 codec, bounded receiving, counters, the tlog.

A :class:`Link` owns

* a *transport* that moves bytes: a pymavlink ``mavutil`` connection opened from a
  URL (:func:`open_transport`: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``,
  ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` or a serial device ``/dev/ttyX``), or an
  in-memory pipe (:class:`MemoryPipe`, for lock-step tests);
* its own MAVLink 2 codec (pymavlink's ``ardupilotmega`` dialect) for what it sends,
  with its system and component ids, and a separate robust parser for what it
  receives (MAVLink 1 and 2 frames are both read);
* :attr:`counters`, a :class:`collections.Counter` of everything that happened
  (``rx_bytes``, ``rx_messages``, ``rx_bad_data``, ``rx_truncated``, ``tx_<TYPE>``, ...);
* optionally a :class:`~evade.mavlink.logs.TlogWriter` that logs every message
  received (decoded, whatever its content) and sent.

**Bounded work.** :meth:`Link.poll` parses at most ``max_messages`` frames per call
(bad data included). A datagram transport reads one datagram at a time and treats
each as self-contained (a frame never spans UDP datagrams): an incomplete frame left
at its end is counted as *truncated* and dropped. A stream transport (TCP, serial)
keeps a partial frame for the next read and reads nothing new while a frame's worth of
bytes is waiting, so a flood backs up into the kernel (and, for TCP, the sender).
What a period does not read waits in the socket; what overflows the socket's buffer
is dropped by the kernel (on Linux the count is read back at the end as
``rx_kernel_drops``). Garbage never raises: pymavlink's robust parser returns it
as ``BAD_DATA``, which is counted and logged (rate-limited).
"""

from __future__ import annotations

import logging
import time
from collections import Counter, deque
from dataclasses import dataclass

from ..errors import ConfigError
from .logs import EventLog

logger = logging.getLogger("evade.mavlink")

# ids of the MAVLink common set
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_COMP_ID_ADSB = 156
MAV_TYPE_HELICOPTER = 4
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_GET_HOME_POSITION = 410
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_TYPE_MISSION = 0
MAV_CMD_NAV_WAYPOINT = 16
MAV_COLLISION_SRC_ADSB = 0
MAV_COLLISION_ACTION_NONE = 0
MAV_COLLISION_ACTION_REPORT = 1
MAV_COLLISION_ACTION_ASCEND_OR_DESCEND = 2
MAV_COLLISION_ACTION_MOVE_HORIZONTALLY = 3
MAV_COLLISION_ACTION_HOVER = 6
MAV_COLLISION_THREAT_LEVEL_NONE = 0
MAV_COLLISION_THREAT_LEVEL_LOW = 1
MAV_COLLISION_THREAT_LEVEL_HIGH = 2
MSG_ID_GPS_GLOBAL_ORIGIN = 49
MSG_ID_HOME_POSITION = 242

# ArduCopter flight modes (custom_mode of HEARTBEAT and DO_SET_MODE)
COPTER_MODE_AUTO = 3
COPTER_MODE_GUIDED = 4
COPTER_MODE_LOITER = 5
COPTER_MODE_RTL = 6
COPTER_MODE_AVOID_ADSB = 19
COPTER_MODE_NAMES = {0: "STABILIZE", 2: "ALT_HOLD", COPTER_MODE_AUTO: "AUTO",
                     COPTER_MODE_GUIDED: "GUIDED", COPTER_MODE_LOITER: "LOITER",
                     COPTER_MODE_RTL: "RTL", 9: "LAND", 17: "BRAKE",
                     COPTER_MODE_AVOID_ADSB: "AVOID_ADSB"}

SERIAL_PREFIXES = ("/dev/", "COM")
URL_SCHEMES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:")


def dialect():
    """pymavlink's MAVLink 2 ``ardupilotmega`` dialect module (a superset of common)."""
    try:
        from pymavlink.dialects.v20 import ardupilotmega
    except ImportError:  # pragma: no cover - pymavlink is an optional extra
        raise ConfigError("pymavlink", "is not installed (pip install evade[mavlink])") from None
    return ardupilotmega


# ----------------------------------------------------------------------------------------
# transports


class MavutilTransport:
    """Bytes over a pymavlink ``mavutil`` connection (UDP, TCP or serial)."""

    def __init__(self, connection, datagram: bool, url: str):
        self.connection = connection
        self.datagram = datagram
        self.url = url
        self.closed = False
        if hasattr(connection, "handle_eof"):
            # mavtcp prints and reconnects (blocking) on EOF: mark the stream closed instead
            connection.handle_eof = self._peer_closed
            connection.handle_disconnect = self._peer_closed

    def _peer_closed(self) -> None:
        self.closed = True

    def read(self) -> bytes:
        """One datagram, or the bytes waiting on a stream (up to 4096); ``b""`` if none
        (or once a TCP peer has closed the connection)."""
        if self.closed:
            return b""
        data = self.connection.recv(4096)
        return bytes(data) if data else b""

    def write(self, data: bytes) -> None:
        self.connection.write(bytes(data))

    def kernel_drops(self) -> int | None:
        """Datagrams the kernel dropped because this UDP socket's buffer was full (Linux,
        from ``/proc/net/udp``; None elsewhere or for streams)."""
        sock = getattr(self.connection, "port", None)
        if not self.datagram or sock is None:
            return None
        return udp_socket_drops(sock)

    def close(self) -> None:
        try:
            self.connection.close()
        except OSError:
            pass


def udp_socket_drops(sock) -> int | None:
    """The ``drops`` count of a UDP socket in ``/proc/net/udp{,6}`` (matched by inode), or
    None when it cannot be read."""
    import os

    try:
        inode = str(os.fstat(sock.fileno()).st_ino)
    except (OSError, ValueError):
        return None
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table) as handle:
                next(handle)
                for line in handle:
                    fields = line.split()
                    if len(fields) >= 13 and fields[9] == inode:
                        return int(fields[-1])
        except (OSError, ValueError, StopIteration):
            continue
    return None


def check_url(url: str, field: str = "--connect") -> str:
    """``url`` if it names a supported transport, else :class:`ConfigError`."""
    text = str(url).strip()
    if text.startswith(URL_SCHEMES):
        scheme, _, address = text.partition(":")
        host, sep, port = address.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(field, f"{text!r}: expected {scheme}:HOST:PORT with a port in "
                                     "1..65535")
        return text
    if text.startswith(SERIAL_PREFIXES):
        return text
    raise ConfigError(field, f"{text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
                             "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device (/dev/...)")


MIN_BAUD = 50
MAX_BAUD = 4_000_000
"""Serial rates accepted [baud]: Linux termios' B50 ... B4000000 (ArduPilot's
``SERIALn_BAUD`` tops out at 2 Mbaud, USB-serial adapters at 3-4 Mbaud)."""
STANDARD_BAUDS = (50, 75, 110, 134, 150, 200, 300, 600, 1200, 1800, 2400, 4800, 9600,
                  19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                  1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
"""The termios rates; another rate in range is passed on (pyserial sets a custom one)."""


def check_baud(baud, field: str = "--baud") -> int:
    """``baud`` if it is an integer serial rate in :data:`MIN_BAUD` .. :data:`MAX_BAUD`,
    else :class:`ConfigError`."""
    if isinstance(baud, bool) or not isinstance(baud, int) or \
            not MIN_BAUD <= baud <= MAX_BAUD:
        raise ConfigError(field, f"must be a serial rate from {MIN_BAUD} to {MAX_BAUD:,} baud "
                                 f"(e.g. 57600, 115200, 921600), got {baud!r}")
    return baud


TCP_ATTEMPTS = 3
"""Attempts of a refused TCP connection, 1 s apart (pymavlink's default)."""


def open_transport(url: str, *, baud: int = 115200, system_id: int = 255,
                   component_id: int = 0, timeout: float | None = None) -> MavutilTransport:
    """Open ``url`` with ``mavutil.mavlink_connection`` (module doc); ConfigError if the
    URL is not one of the supported forms or if it cannot be opened (a refused or timed
    out TCP connection, a missing serial device: field ``--connect``).

    ``timeout`` [s] bounds the opening of a TCP connection (None: the system's); the
    other transports open at once.
    """
    import contextlib
    import socket
    import sys

    url = check_url(url)
    baud = check_baud(baud)
    dialect()
    from pymavlink import mavutil

    if url.startswith(SERIAL_PREFIXES):
        try:
            import serial  # noqa: F401  (pymavlink's serial transport needs pyserial)
        except ImportError:
            raise ConfigError("--connect", "a serial device needs pyserial "
                                           "(pip install pyserial)") from None
    tcp = url.startswith("tcp:")
    attempts, per_attempt = TCP_ATTEMPTS, None
    if tcp and timeout is not None:
        # attempts x per_attempt + (attempts - 1) s of pymavlink's pauses = timeout
        timeout = max(float(timeout), 0.01)
        attempts = int(min(TCP_ATTEMPTS, max(1, (timeout + 1) // 2)))
        per_attempt = (timeout - (attempts - 1)) / attempts
    previous = socket.getdefaulttimeout()
    try:
        # pymavlink prints its retries on stdout: that is the --json channel
        with contextlib.redirect_stdout(sys.stderr):
            if per_attempt is not None:
                socket.setdefaulttimeout(per_attempt)
            connection = mavutil.mavlink_connection(url, baud=baud, source_system=system_id,
                                                    source_component=component_id,
                                                    retries=attempts)
    except OSError as error:
        reason = error.strerror or str(error) or type(error).__name__
        if isinstance(error, TimeoutError) or reason == "timed out":
            reason = f"no answer within {timeout:g} s" if timeout is not None else "timed out"
        raise ConfigError("--connect", f"{url}: cannot connect: {reason}") from None
    finally:
        socket.setdefaulttimeout(previous)
    return MavutilTransport(connection, datagram=url.startswith("udp"), url=url)


class MemoryEndpoint:
    """One end of a :class:`MemoryPipe`: datagrams in, datagrams out."""

    datagram = True

    def __init__(self, inbox: deque, outbox: deque, url: str):
        self.inbox = inbox
        self.outbox = outbox
        self.url = url

    def read(self) -> bytes:
        return self.inbox.popleft() if self.inbox else b""

    def write(self, data: bytes) -> None:
        self.outbox.append(bytes(data))

    def inject(self, data: bytes) -> None:
        """Deliver ``data`` to this endpoint as if the peer had sent it (tests)."""
        self.inbox.append(bytes(data))

    def close(self) -> None:
        pass


class MemoryPipe:
    """Two connected in-memory datagram endpoints ``a`` and ``b`` (lock-step runs)."""

    def __init__(self):
        a_to_b, b_to_a = deque(), deque()
        self.a = MemoryEndpoint(inbox=b_to_a, outbox=a_to_b, url="memory:a")
        self.b = MemoryEndpoint(inbox=a_to_b, outbox=b_to_a, url="memory:b")


# ----------------------------------------------------------------------------------------
# the link


@dataclass
class Received:
    """A decoded message and the time it was read [s, the link's clock]."""

    message: object
    time: float

    @property
    def type(self) -> str:
        return self.message.get_type()

    @property
    def source(self) -> tuple[int, int]:
        return self.message.get_srcSystem(), self.message.get_srcComponent()


class _Sink:
    """The file object the codec writes packed frames to."""

    def __init__(self, link):
        self.link = link

    def write(self, buf) -> None:
        self.link._write(buf)


class Link:
    """A MAVLink endpoint (module doc).

    Parameters
    ----------
    transport : MavutilTransport or MemoryEndpoint
    system_id, component_id : int, the ids this end sends with (1..255)
    clock : callable () -> float [s], monotonic; stamps what is received
    tlog : TlogWriter or None
    """

    def __init__(self, transport, *, system_id: int, component_id: int,
                 clock=time.monotonic, tlog=None):
        for name, value in (("system_id", system_id), ("component_id", component_id)):
            if not isinstance(value, int) or not 1 <= value <= 255:
                raise ConfigError(name, f"must be an integer in 1..255, got {value!r}")
        self.mavlink = dialect()
        self.transport = transport
        self.system_id = system_id
        self.component_id = component_id
        self.clock = clock
        self.tlog = tlog
        self.codec = self.mavlink.MAVLink(_Sink(self), srcSystem=system_id,
                                          srcComponent=component_id)
        self.parser = self.mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.counters: Counter = Counter()
        self.events = EventLog(logger, clock)
        self.last_poll_messages = 0

    # --- sending
    def send(self, message) -> None:
        """Pack and send ``message`` (a pymavlink message object) with this end's ids."""
        self.codec.send(message)
        self.counters[f"tx_{message.get_type()}"] += 1
        self.counters["tx_messages"] += 1

    def _write(self, buf) -> None:
        try:
            self.transport.write(buf)
        except OSError as error:
            self.counters["tx_errors"] += 1
            self.events.event("tx_error", str(error))
        self.counters["tx_bytes"] += len(buf)
        if self.tlog is not None:
            self.tlog.write(buf)

    # --- receiving
    def _reset_parser(self) -> None:
        self.parser.buf = bytearray()
        self.parser.buf_index = 0
        self.parser.expected_length = self.mavlink.HEADER_LEN_V1 + 2

    def _read(self) -> bytes:
        try:
            data = self.transport.read()
        except OSError as error:
            self.counters["rx_errors"] += 1
            self.events.event("rx_error", str(error))
            return b""
        if data:
            self.counters["rx_chunks"] += 1
            self.counters["rx_bytes"] += len(data)
        return data

    def _parse(self, data: bytes):
        try:
            return self.parser.parse_char(data)
        except Exception as error:  # pymavlink raises on a few malformed frames
            self.counters["rx_parser_errors"] += 1
            self.events.event("rx_parser_error", f"{type(error).__name__}: {error}")
            self._reset_parser()
            return None

    def poll(self, max_messages: int) -> list[Received]:
        """Read and decode at most ``max_messages`` frames (module doc: bounded work);
        the valid messages in the order received (bad data is counted, not returned)."""
        out: list[Received] = []
        work = 0
        stream_limit = 280  # bytes: a whole MAVLink 2 frame with signature
        while work < max_messages:
            message = self._parse(b"") if self.parser.buf_len() > 0 else None
            if message is None:
                if self.transport.datagram and self.parser.buf_len() > 0:
                    self.counters["rx_truncated"] += 1
                    self.events.event("rx_truncated", f"{self.parser.buf_len()} bytes of an "
                                                      "incomplete frame at a datagram's end")
                    self._reset_parser()
                elif not self.transport.datagram and self.parser.buf_len() >= stream_limit:
                    break
                data = self._read()
                if not data:
                    break
                message = self._parse(data)
                if message is None:
                    continue
            work += 1
            kind = message.get_type()
            if kind == "BAD_DATA":
                self.counters["rx_bad_data"] += 1
                self.events.event("rx_bad_data", str(getattr(message, "reason", "")))
                continue
            if kind.startswith("UNKNOWN"):
                self.counters["rx_unknown"] += 1
                self.events.event("rx_unknown", kind)
                continue
            self.counters["rx_messages"] += 1
            out.append(Received(message, self.clock()))
            if self.tlog is not None:
                self.tlog.write(message.get_msgbuf())
        if work >= max_messages:
            self.counters["rx_budget_reached"] += 1
        self.last_poll_messages = work
        return out

    def close(self) -> None:
        drops = getattr(self.transport, "kernel_drops", lambda: None)()
        if drops is not None:
            self.counters["rx_kernel_drops"] = drops
        self.transport.close()
        if self.tlog is not None:
            self.tlog.close()
