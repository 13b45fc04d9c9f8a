"""The Technaid Tech-MCS hub as a ``Source``, behind a small driver interface.

The Tech-MCS SDK is Windows-only and not shipped with hri, so hri never imports it.
A *driver* wraps it: any object with the methods of ``TechMcsDriver``::

    class MyDriver:
        def open(self, port: str) -> None: ...        # connect to the hub, e.g. "COM3"
        def imu_ids(self) -> list[int]: ...           # after open: ids of the IMUs the hub sees
        def start(self, rate_hz: float) -> None: ...  # begin streaming at rate_hz
        def poll(self) -> list[TechMcsFrame]: ...     # frames since the last poll; never blocks
        def stop(self) -> None: ...                   # end streaming
        def close(self) -> None: ...                  # release the hub

Put it on the Python path and name it ``package.module:Class`` (``load_driver``); it is
built with no arguments. A method signals failure by raising any exception: the source
turns it into a one-line ``UserError`` naming the port and the step that failed.

A ``TechMcsFrame`` holds one instant of the hub: ``device_ns``, the hub's time of the
frame (ns, any origin, increasing), and one ``TechMcsReading`` per IMU id, in these units
(the driver converts from whatever the SDK gives):

- ``euler_deg``: the hub's EKF orientation in degrees, ordered (roll, pitch, yaw), i.e.
  axes (x, y, z), applied intrinsic ZYX: yaw about z, then pitch about the new y, then
  roll about the new x (as in ``pipeline.layout``). The rotation takes vectors in the
  sensor frame to the hub's earth frame.
- ``acc``: m/s², sensor frame, gravity included, as an accelerometer reads it (≈ 9.81
  pointing up at rest).
- ``gyr_dps``: angular velocity in degrees per second, sensor frame.
- ``mag_ut``: magnetic field in microtesla, sensor frame, or ``None``.

The source converts to SI (quaternion w x y z with w >= 0 from the Euler angles through
``pipeline.rotations``; rad/s; tesla; a NaN angle gives a NaN quaternion). It
stamps a frame with its device time shifted onto the host clock (fixed at the first poll
that returns frames), so the hub's even spacing survives; ``log_ns`` is the host's
time.time_ns() at the poll. Layout scale and offset are not applied: a driver delivers
physical units.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from pipeline.errors import UserError
from pipeline.plugins import load_object
from pipeline.frames import Batch, ImuBatch
from pipeline.layout import Layout, load_layout
from pipeline.protocol import Step
from pipeline.rotations import euler_to_quat

#: Quantities a Tech-MCS site can deliver (orientation as quat: ImuBatch has no Euler field).
SUPPORTED = ("quat", "acc", "gyr", "mag")
#: A frame stamped after its arrival is read this long after it at the latest (ns): the frame watchdog's 200 ms.
AHEAD_NS = 200_000_000


@dataclass(frozen=True)
class TechMcsReading:
    """One IMU at one instant, in the units the module docstring lists."""

    euler_deg: tuple[float, float, float]  # roll, pitch, yaw (x, y, z), intrinsic ZYX
    acc: tuple[float, float, float]  # m/s², gravity included
    gyr_dps: tuple[float, float, float]  # deg/s
    mag_ut: tuple[float, float, float] | None = None  # µT


@dataclass(frozen=True)
class TechMcsFrame:
    """One instant of the hub: its time and a reading per IMU id."""

    device_ns: int
    imus: Mapping[int, TechMcsReading]


@runtime_checkable
class TechMcsDriver(Protocol):
    """What hri needs from the vendor SDK; see the module docstring."""

    def open(self, port: str) -> None: ...

    def imu_ids(self) -> list[int]: ...

    def start(self, rate_hz: float) -> None: ...

    def poll(self) -> list[TechMcsFrame]: ...

    def stop(self) -> None: ...

    def close(self) -> None: ...


_DRIVER_METHODS = ("open", "imu_ids", "start", "poll", "stop", "close")


def load_driver(spec: str) -> TechMcsDriver:
    """Build the driver a ``"package.module:Class"`` path names (called with no arguments)."""
    obj = load_object(spec, "Tech-MCS driver")
    try:
        driver = obj()
    except Exception as exc:  # e.g. the SDK's DLL is missing: the user's install, one line
        raise UserError(f"Tech-MCS driver {spec!r}: {_reason(exc)}") from None
    missing = [m for m in _DRIVER_METHODS if not callable(getattr(driver, m, None))]
    if missing:
        raise UserError(f"Tech-MCS driver {spec!r} lacks {', '.join(missing)}")
    return driver


def _reason(exc: BaseException) -> str:
    return " ".join((str(exc) or type(exc).__name__).split())


class TechMcsSource:
    """Frames of a Tech-MCS hub, one ``ImuBatch`` per layout site.

    ``sites`` maps each hub IMU id to a site of ``layout`` (default ``technaid-5``); every
    site needs exactly one id. Without it, ids 1, 2, ... go to the layout's sites in order
    (technaid-5: torso, right_upper_arm, right_forearm, left_upper_arm, left_forearm).
    Readings of ids not in ``sites`` are skipped and their ids collected in ``unmapped_ids``.
    """

    def __init__(
        self,
        driver: TechMcsDriver,
        port: str,
        sites: Mapping[int, str] | None = None,
        layout: Layout | None = None,
        *,
        poll_s: float = 0.02,
    ) -> None:
        self.layout = layout if layout is not None else load_layout("technaid-5")
        self.name = f"techmcs:{port}"
        self.has_uwb = False  # the tag comes with --uwb (kio.WithUwb)
        self.driver = driver
        self.port = port
        self.poll_s = poll_s
        if sites is None:
            sites = {i: name for i, name in enumerate(self.layout.site_names, start=1)}
        for name in sites.values():
            self.layout.site(name)  # UserError for a site the layout lacks
        for site in self.layout.sites:
            unsupported = [q for q in site.quantities if q not in SUPPORTED]
            if unsupported:
                raise UserError(
                    f"layout {self.layout.name!r} site {site.name!r}: a Tech-MCS hub cannot deliver "
                    f"{', '.join(unsupported)} (only {', '.join(SUPPORTED)})"
                )
            ids = sorted(i for i, s in sites.items() if s == site.name)
            if len(ids) != 1:
                raise UserError(f"Tech-MCS sites: layout site {site.name!r} needs one IMU id, got {ids or 'none'}")
        self.sites = dict(sites)
        self._unmapped: set[int] = set()
        self._pending: list[tuple[int, int, int, TechMcsReading]] = []  # stamp, log, id, reading
        self._offset_ns: int | None = None
        self._opened = False
        self._started = False

    @property
    def unmapped_ids(self) -> frozenset[int]:
        """Hub IMU ids seen (at connect or in frames) that ``sites`` does not map."""
        return frozenset(self._unmapped)

    def _error(self, step: str, exc: BaseException) -> UserError:
        if isinstance(exc, UserError):
            return exc
        return UserError(f"Tech-MCS hub on {self.port}: {step} failed: {_reason(exc)}")

    def connect(self) -> None:
        """Open the hub, check every mapped IMU is there, and start streaming at the layout's rate."""
        if self._opened:
            return
        try:
            self.driver.open(self.port)
        except Exception as exc:
            raise self._error("open", exc) from None
        self._opened = True
        try:
            try:
                present = set(self.driver.imu_ids())
            except Exception as exc:
                raise self._error("listing IMUs", exc) from None
            missing = sorted(set(self.sites) - present)
            if missing:
                names = ", ".join(f"{i} ({self.sites[i]})" for i in missing)
                seen = ", ".join(map(str, sorted(present))) or "none"
                raise UserError(f"Tech-MCS hub on {self.port}: no IMU {names}; the hub sees {seen}")
            self._unmapped |= present - set(self.sites)
            try:
                self.driver.start(self.layout.rate_hz)
            except Exception as exc:
                raise self._error("start", exc) from None
            self._started = True
        except UserError:
            self._opened = False
            try:
                self.driver.close()
            except Exception:  # already failing: the first error is the one to report
                pass
            raise

    def now_ns(self) -> int:
        return time.time_ns()

    def monotonic_ns(self) -> int:
        """The host's monotonic clock: the hub's may jump, the wall clock may be set."""
        return time.monotonic_ns()

    def cue(self, step: Step) -> None:
        """A person performs the step; the hub need not know."""

    def read(self, until_ns: int | None = None) -> Batch:
        """Frames polled so far and stamped up to ``until_ns``; waits at most ``poll_s`` for one.
        A frame stamped later than it arrived (the hub's clock ran ahead or jumped forward) is
        held for its stamp no more than ``AHEAD_NS`` past its arrival: the runtime is to see a
        jump at once, not the jump's length later."""
        deadline = time.monotonic() + self.poll_s
        while True:
            self._poll()
            if any(until_ns is None or self._due(s) <= until_ns for s in self._pending) or time.monotonic() >= deadline:
                break
            time.sleep(0.002)
        if until_ns is None:
            ready, self._pending = self._pending, []
        else:
            ready = [s for s in self._pending if self._due(s) <= until_ns]
            self._pending = [s for s in self._pending if self._due(s) > until_ns]
        return Batch(imu=self._batches(ready))

    @staticmethod
    def _due(sample: tuple[int, int, int, TechMcsReading]) -> int:
        """When a polled sample may be read: at its stamp, or ``AHEAD_NS`` after its arrival if sooner."""
        return min(sample[0], sample[1] + AHEAD_NS)

    def close(self) -> None:
        """Stop and release the hub; safe twice. Reports the first driver failure."""
        errors = []
        for flag, step, call in (("_started", "stop", self.driver.stop), ("_opened", "close", self.driver.close)):
            if getattr(self, flag):
                setattr(self, flag, False)
                try:
                    call()
                except Exception as exc:
                    errors.append(self._error(step, exc))
        self._pending = []
        self._offset_ns = None
        if errors:
            raise errors[0]

    def _poll(self) -> None:
        try:
            frames = self.driver.poll()
        except Exception as exc:
            raise self._error("reading frames", exc) from None
        if not frames:
            return
        log_ns = time.time_ns()
        if self._offset_ns is None:  # the newest frame waited least in buffers
            self._offset_ns = log_ns - frames[-1].device_ns
        for frame in frames:
            stamp = frame.device_ns + self._offset_ns
            for imu_id, reading in frame.imus.items():
                if imu_id in self.sites:
                    self._pending.append((stamp, log_ns, imu_id, reading))
                else:
                    self._unmapped.add(imu_id)

    def _batches(self, samples: list[tuple[int, int, int, TechMcsReading]]) -> tuple[ImuBatch, ...]:
        batches = []
        for site in self.layout.sites:
            rows = [s for s in samples if self.sites[s[2]] == site.name]
            if not rows:
                continue
            readings = [r for *_, r in rows]
            si: dict[str, np.ndarray] = {}
            if site.has("quat"):
                si["quat"] = euler_to_quat(np.deg2rad(np.array([r.euler_deg for r in readings], dtype=float)))
            if site.has("acc"):
                si["acc"] = np.array([r.acc for r in readings], dtype=float)
            if site.has("gyr"):
                si["gyr"] = np.deg2rad(np.array([r.gyr_dps for r in readings], dtype=float))
            if site.has("mag"):
                ut = [r.mag_ut if r.mag_ut is not None else (np.nan,) * 3 for r in readings]
                si["mag"] = np.array(ut, dtype=float) * 1e-6
            batches.append(ImuBatch(
                site=site.name,
                stamp_ns=np.array([s[0] for s in rows], dtype=np.int64),
                log_ns=np.array([s[1] for s in rows], dtype=np.int64),
                **si,
            ))
        return tuple(batches)
