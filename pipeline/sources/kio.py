"""Position fixes of the worker's ELIKO KIO UWB tag, read as text lines over TCP or serial.

Addresses::

    tcp://127.0.0.1:7777                   # KIO server output stream
    serial:///dev/ttyUSB0?baud=115200      # a tag or listener on a serial port (pyserial, in hri[runtime])

A background thread reads bytes, cuts them into lines (CR, LF or CRLF; a line may span
packets; a line longer than ``KioOptions.max_line_bytes`` is dropped whole), parses each
line and buffers the fixes with the host's receive time; ``drain`` hands them over.
A malformed line is counted in ``stats``, never raised. When the link drops, the thread
reopens it with exponential backoff; ``connected`` and ``last_error`` say how it stands.

The KIO's line format is not public here, so the default parser reads a documented
stand-in (``parse_default``); any ``Callable[[str], UwbFix | None]`` may replace it, or
its dotted path ``"package.module:function"`` (for the CLI). A parser returns a fix,
returns ``None`` for a well-formed line that is not a position, and raises for garbage.

``WithUwb`` wraps a live IMU source and adds the drained fixes to every batch.
"""

from __future__ import annotations

import importlib.util
import re
import socket
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, replace
from math import isfinite
from typing import Callable
from urllib.parse import parse_qs, urlsplit

import numpy as np

from pipeline.errors import UserError
from pipeline.plugins import load_object
from pipeline.frames import Batch, UwbBatch
from pipeline.layout import Layout
from pipeline.protocol import Step
from pipeline.sources.base import Source


@dataclass(frozen=True)
class UwbFix:
    """One position of a tag: metres in the cell frame, and the device's time if it sent one.

    ``device_ns`` may have any origin (device boot, Unix epoch): the reader aligns it to the
    host clock once per connection, keeping the device's spacing of fixes.
    """

    tag: str
    x: float
    y: float
    z: float
    device_ns: int | None = None


Parser = Callable[[str], UwbFix | None]

_RECORD = re.compile(r"[A-Z][A-Z0-9_]*,")


def _finite(text: str) -> float:
    value = float(text)
    if not isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def parse_default(line: str) -> UwbFix | None:
    """Parse the stand-in KIO format ``POS,<tag>,<x>,<y>,<z>[,<t_ms>]``.

    x, y, z are metres; ``t_ms`` is the optional device time in milliseconds (decimals
    allowed). Another record type (``WORD,...``, e.g. ``RNG,...``) gives ``None``; anything
    else, or a POS record with wrong fields, raises ``ValueError``.
    """
    line = line.strip()
    if not _RECORD.match(line):
        raise ValueError("not a KIO record (TYPE,field,...)")
    fields = [f.strip() for f in line.split(",")]
    if fields[0] != "POS":
        return None
    if len(fields) not in (5, 6) or not fields[1]:
        raise ValueError(f"POS needs tag,x,y,z[,t_ms], got {len(fields) - 1} fields")
    x, y, z = (_finite(f) for f in fields[2:5])
    device_ns = round(_finite(fields[5]) * 1e6) if len(fields) == 6 else None
    return UwbFix(fields[1], x, y, z, device_ns)


def resolve_parser(parser: Parser | str) -> Parser:
    """A parser itself, or the one a dotted path ``"package.module:function"`` names."""
    resolved = load_object(parser, "KIO parser") if isinstance(parser, str) else parser
    if not callable(resolved):
        raise UserError(f"KIO parser {parser!r} is not callable")
    return resolved


@dataclass(frozen=True)
class KioAddress:
    """A parsed address: ``tcp`` with host and port, or ``serial`` with device and baud."""

    text: str
    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 115200


def parse_address(text: str) -> KioAddress:
    """``tcp://HOST:PORT`` or ``serial://DEVICE[?baud=N]``; UserError naming the address."""
    usage = f"bad KIO address {text!r}: expected tcp://HOST:PORT or serial:///dev/ttyUSB0?baud=115200"
    parts = urlsplit(text)
    try:
        if parts.scheme == "tcp" and parts.hostname and parts.port and not parts.path.strip("/") and not parts.query:
            return KioAddress(text, "tcp", host=parts.hostname, port=parts.port)
        if parts.scheme == "serial" and parts.netloc + parts.path:
            query = parse_qs(parts.query, strict_parsing=bool(parts.query))
            if set(query) - {"baud"} or len(query.get("baud", ["0"])) != 1:
                raise ValueError
            baud = int(query["baud"][0]) if "baud" in query else 115200
            if baud <= 0:
                raise ValueError
            if importlib.util.find_spec("serial") is None:  # checked with the address: before anything opens
                raise UserError(f'KIO at {text}: serial addresses need pyserial: pip install "hri[runtime]"')
            return KioAddress(text, "serial", device=parts.netloc + parts.path, baud=baud)
    except ValueError:  # a port out of range, a baud that is not a number, a stray query
        pass
    raise UserError(usage)


@dataclass(frozen=True)
class KioOptions:
    """How patiently the reader talks to the KIO, and how much it keeps."""

    connect_timeout_s: float = 1.0
    read_timeout_s: float = 0.05  # also how soon the thread notices close()
    backoff_s: float = 0.1  # first wait before reconnecting; doubles per failure
    max_backoff_s: float = 5.0
    max_line_bytes: int = 1024
    max_buffered: int = 100_000  # fixes kept while nobody drains; the oldest go first


@dataclass(frozen=True)
class KioStats:
    """Counts since the reader was made (a snapshot)."""

    lines: int = 0  # complete lines handed to the parser
    fixes: int = 0  # positions buffered
    other: int = 0  # well-formed lines that are not positions
    malformed: int = 0  # lines the parser rejected
    overlong: int = 0  # lines longer than max_line_bytes, dropped unparsed
    other_tags: int = 0  # positions of a tag other than the one followed
    overflow: int = 0  # buffered positions dropped because nobody drained them
    reconnects: int = 0
    last_malformed: str = ""  # the parser's complaint and the line, for diagnosis


class LineSplitter:
    """Bytes in, complete lines out, however the bytes were chopped.

    CR, LF and CRLF end a line; blank lines vanish; a line longer than ``max_bytes`` is
    dropped whole and counted in ``overlong``, so garbage without newlines cannot grow memory.
    """

    def __init__(self, max_bytes: int = 1024) -> None:
        self.max_bytes = max_bytes
        self.overlong = 0
        self._buf = bytearray()
        self._discarding = False

    def reset(self) -> None:
        """Forget a partial line (the link dropped mid-line)."""
        self._buf.clear()
        self._discarding = False

    def feed(self, data: bytes) -> list[bytes]:
        *complete, tail = data.replace(b"\r", b"\n").split(b"\n")
        lines = []
        for part in complete:
            if self._discarding:
                self._discarding = False
                continue
            line = bytes(self._buf + part)
            self._buf.clear()
            if len(line) > self.max_bytes:
                self.overlong += 1
            elif line:
                lines.append(line)
        if not self._discarding:
            self._buf += tail
            if len(self._buf) > self.max_bytes:
                self._buf.clear()
                self._discarding = True
                self.overlong += 1
        return lines


class _TcpLink:
    def __init__(self, address: KioAddress, options: KioOptions) -> None:
        self._sock = socket.create_connection((address.host, address.port), timeout=options.connect_timeout_s)
        self._sock.settimeout(options.read_timeout_s)

    def read(self) -> bytes:
        """Bytes that arrived, ``b""`` if none within the read timeout; raises when closed."""
        try:
            data = self._sock.recv(65536)
        except TimeoutError:
            return b""
        if not data:
            raise ConnectionError("connection closed by the KIO")
        return data

    def close(self) -> None:
        self._sock.close()


class _SerialLink:
    def __init__(self, address: KioAddress, options: KioOptions) -> None:
        import serial  # in hri[runtime]; parse_address refused a serial address without it

        self._port = serial.Serial(address.device, baudrate=address.baud, timeout=options.read_timeout_s)

    def read(self) -> bytes:
        return self._port.read(max(1, self._port.in_waiting))

    def close(self) -> None:
        self._port.close()


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return " ".join(text.split())


class KioReader:
    """Reads fixes in a background thread from ``connect`` until ``close``.

    ``tag`` is the tag to follow; left ``None``, it becomes the first tag heard. Fixes of
    any other tag are counted in ``stats.other_tags``, since one ``UwbBatch`` is one tag.
    """

    def __init__(
        self,
        address: str,
        parser: Parser | str = parse_default,
        tag: str | None = None,
        *,
        options: KioOptions = KioOptions(),
    ) -> None:
        self.address = parse_address(address)
        self.parser = resolve_parser(parser)
        self.tag = tag
        self.options = options
        self._link_type = _TcpLink if self.address.scheme == "tcp" else _SerialLink
        self._lock = threading.Lock()
        self._fixes: deque[tuple[int, int, float, float, float]] = deque(maxlen=options.max_buffered)
        self._counts: Counter[str] = Counter()
        self._last_malformed = ""
        self._splitter = LineSplitter(options.max_line_bytes)
        self._offset_ns: int | None = None  # host minus device time, per connection
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._connected = False
        self._last_error: str | None = None

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def last_error(self) -> str | None:
        """Why the link last failed or dropped, or None if it never did."""
        return self._last_error

    @property
    def stats(self) -> KioStats:
        with self._lock:
            return KioStats(**self._counts, overlong=self._splitter.overlong, last_malformed=self._last_malformed)

    def connect(self) -> None:
        """Open the link now (UserError naming the address if that fails), then read in the background."""
        if self._thread is not None:
            return
        try:
            link = self._link_type(self.address, self.options)
        except OSError as exc:
            raise UserError(f"cannot connect to KIO at {self.address.text}: {_reason(exc)}") from None
        self._stop = threading.Event()  # a thread still leaving after close() keeps its own
        self._thread = threading.Thread(
            target=self._run, args=(link, self._stop), name=f"kio {self.address.text}", daemon=True
        )
        self._thread.start()

    def drain(self, until_ns: int | None = None) -> UwbBatch:
        """The fixes buffered so far (those stamped up to ``until_ns``), removed from the buffer."""
        with self._lock:
            if until_ns is None:
                ready = list(self._fixes)
                self._fixes.clear()
            else:
                ready = [f for f in self._fixes if f[0] <= until_ns]
                kept = [f for f in self._fixes if f[0] > until_ns]
                self._fixes.clear()
                self._fixes.extend(kept)
        return UwbBatch(
            stamp_ns=np.array([f[0] for f in ready], dtype=np.int64),
            log_ns=np.array([f[1] for f in ready], dtype=np.int64),
            pos=np.array([f[2:] for f in ready], dtype=float).reshape(len(ready), 3),
        )

    def close(self) -> None:
        """Stop the thread and release the link; returns within about a second, safe twice."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=1.0)

    def _run(self, link: _TcpLink | _SerialLink | None, stop: threading.Event) -> None:
        backoff = self.options.backoff_s
        while not stop.is_set():
            if link is None:
                try:
                    link = self._link_type(self.address, self.options)
                except OSError as exc:
                    self._last_error = _reason(exc)
                    stop.wait(backoff)
                    backoff = min(2 * backoff, self.options.max_backoff_s)
                    continue
                backoff = self.options.backoff_s
                with self._lock:
                    self._counts["reconnects"] += 1
            self._connected = True
            try:
                while not stop.is_set():
                    data = link.read()
                    if data:
                        log_ns = time.time_ns()
                        self._take(self._splitter.feed(data), log_ns)
            except OSError as exc:
                self._last_error = _reason(exc)
            finally:
                self._connected = False
                link.close()
                link = None
                self._splitter.reset()
                self._offset_ns = None

    def _take(self, lines: list[bytes], log_ns: int) -> None:
        fixes = []
        with self._lock:
            for raw in lines:
                self._counts["lines"] += 1
                text = raw.decode("utf-8", errors="replace")
                try:
                    fix = self.parser(text)
                except Exception as exc:  # a plug-in parser's failure is a bad line, not a dead reader
                    self._counts["malformed"] += 1
                    self._last_malformed = f"{type(exc).__name__}: {exc} in {text[:80]!r}"
                    continue
                if fix is None:
                    self._counts["other"] += 1
                    continue
                if self.tag is None:
                    self.tag = fix.tag
                if fix.tag != self.tag:
                    self._counts["other_tags"] += 1
                    continue
                if fix.device_ns is None:
                    stamp = log_ns
                else:
                    if self._offset_ns is None:
                        self._offset_ns = log_ns - fix.device_ns
                    stamp = fix.device_ns + self._offset_ns
                fixes.append((stamp, log_ns, fix.x, fix.y, fix.z))
            overflow = max(0, len(self._fixes) + len(fixes) - self.options.max_buffered)
            self._counts["overflow"] += overflow
            self._counts["fixes"] += len(fixes)
            self._fixes.extend(fixes)


def _concat(a: UwbBatch, b: UwbBatch) -> UwbBatch:
    stamp = np.concatenate([a.stamp_ns, b.stamp_ns])
    order = np.argsort(stamp, kind="stable")
    return UwbBatch(stamp[order], np.concatenate([a.log_ns, b.log_ns])[order], np.concatenate([a.pos, b.pos])[order])


class WithUwb:
    """A live IMU source with the KIO's fixes added to every batch (``Batch.uwb``).

    The IMU source must run on the host clock (a live device), as the fixes do.
    """

    has_uwb = True

    def __init__(self, imu_source: Source, uwb: KioReader) -> None:
        self.imu_source = imu_source
        self.uwb = uwb

    @property
    def layout(self) -> Layout:
        return self.imu_source.layout

    @property
    def name(self) -> str:
        return f"{self.imu_source.name}+kio"

    def connect(self) -> None:
        self.imu_source.connect()
        try:
            self.uwb.connect()
        except BaseException:
            self.imu_source.close()
            raise

    def now_ns(self) -> int:
        return self.imu_source.now_ns()

    def monotonic_ns(self) -> int:
        return self.imu_source.monotonic_ns()

    def cue(self, step: Step) -> None:
        self.imu_source.cue(step)

    def read(self, until_ns: int | None = None) -> Batch:
        batch = self.imu_source.read(until_ns)
        fixes = self.uwb.drain(until_ns)
        if batch.uwb is not None:
            fixes = _concat(batch.uwb, fixes)
        return replace(batch, uwb=fixes if len(fixes) else None)

    def close(self) -> None:
        try:
            self.uwb.close()
        finally:
            self.imu_source.close()
