"""Sensor layouts: which sites exist, what each measures on which axes, and how to get SI units.

A layout is data (YAML). Each site lists its quantities with the axes present::

    name: wrist-only
    rate_hz: 62.5
    sites:
      wrist:
        acc: {axes: xyz, scale: 0.0287, offset: -14.7}   # raw counts -> m/s²
        gyr: {axes: xz, scale: [0.0019, 0.0019], offset: [-2.4, -2.4]}
        quat: wxyz                                        # shorthand: axes only

``scale`` and ``offset`` (one number or one per axis) map raw device values to SI:
``si = raw * scale + offset``. A device that writes its own table (no header, time in
milliseconds) describes it in an optional ``table`` section, read by
``hri recordings import``::

    table:
      columns: [wrist.acc.x, wrist.acc.y, wrist.acc.z, -, time]   # file order; '-' skips one
      time_scale: 0.001                                           # seconds per time unit

Quantities: acc (m/s²), gyr (rad/s), quat (w x y z),
euler (rad, intrinsic ZYX: yaw about z, then pitch about y, then roll about x; axes x y z
are roll, pitch, yaw) and mag (tesla).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.errors import UserError, clip, quote
from pipeline.frames import QUANTITY_AXES
from pipeline.yamlfiles import builtin_names, finite, load


@dataclass(frozen=True)
class Channel:
    """One scalar signal, named ``<site>.<quantity>.<axis>`` as in the table contract."""

    site: str
    quantity: str
    axis: str
    scale: float = 1.0
    offset: float = 0.0

    @property
    def name(self) -> str:
        return f"{self.site}.{self.quantity}.{self.axis}"

    @property
    def index(self) -> int:
        """Position of this axis in the quantity's full vector (``QUANTITY_AXES``)."""
        return QUANTITY_AXES[self.quantity].index(self.axis)


@dataclass(frozen=True)
class Site:
    name: str
    channels: tuple[Channel, ...]

    @property
    def quantities(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(c.quantity for c in self.channels))

    def axes(self, quantity: str) -> tuple[str, ...]:
        return tuple(c.axis for c in self.channels if c.quantity == quantity)

    def has(self, quantity: str) -> bool:
        return any(c.quantity == quantity for c in self.channels)


@dataclass(frozen=True)
class TableFormat:
    """How the device's own table is laid out: ``columns`` names its columns in file order
    when it has no header row (empty: the header names them), ``time_scale`` is the seconds
    per unit of its time column."""

    columns: tuple[str, ...] = ()
    time_scale: float = 1.0

    @property
    def is_default(self) -> bool:
        return self == TableFormat()


SKIP = "-"  # a table column the import ignores
#: Sample rates hri accepts: the IMUs it knows run at 25-1000 Hz; beyond this range a rate
#: is a typo (or an attack: 1e-300 Hz makes the period infinite).
RATE_HZ = (0.1, 10_000.0)


@dataclass(frozen=True)
class Layout:
    name: str
    rate_hz: float
    sites: tuple[Site, ...]
    table: TableFormat = TableFormat()

    @property
    def channels(self) -> tuple[Channel, ...]:
        return tuple(c for s in self.sites for c in s.channels)

    @property
    def site_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sites)

    def site(self, name: str) -> Site:
        for s in self.sites:
            if s.name == name:
                return s
        raise UserError(f"layout {quote(self.name)} has no site {quote(name)} (sites: {clip(', '.join(self.site_names))})")

    def to_dict(self) -> dict[str, Any]:
        """The YAML form, fully spelled out; ``from_dict(to_dict())`` is the identity."""
        sites: dict[str, Any] = {}
        for s in self.sites:
            q: dict[str, Any] = {}
            for quantity in s.quantities:
                chans = [c for c in s.channels if c.quantity == quantity]
                q[quantity] = {
                    "axes": "".join(c.axis for c in chans),
                    "scale": [c.scale for c in chans],
                    "offset": [c.offset for c in chans],
                }
            sites[s.name] = q
        out: dict[str, Any] = {"name": self.name, "rate_hz": self.rate_hz, "sites": sites}
        if not self.table.is_default:
            out["table"] = {"columns": list(self.table.columns), "time_scale": self.table.time_scale}
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: Any, source: str = "layout") -> Layout:
        return _parse(data, source)


def _fail(source: str, field: str, why: str) -> UserError:
    return UserError(f"{source}: field '{clip(field, 100)}': {why}")


def _number(v: Any, source: str, field: str) -> float:
    x = finite(v)
    if x is None:
        raise _fail(source, field, f"{quote(v)} is not a finite number")
    return x


def _numbers(value: Any, n: int, source: str, field: str, default: float) -> list[float]:
    if value is None:
        return [default] * n
    values = value if isinstance(value, list) else [value] * n
    if len(values) != n:
        raise _fail(source, field, f"needs 1 or {n} numbers, got {len(values)}")
    out = [_number(v, source, field) for v in values]
    if field.endswith(".scale") and any(v == 0 for v in out):
        raise _fail(source, field, "a scale of 0 would erase the signal")
    return out


def _parse(data: Any, source: str) -> Layout:
    if not isinstance(data, dict):
        raise UserError(f"{source}: a layout is a mapping with name, rate_hz and sites")
    unknown = set(data) - {"name", "rate_hz", "sites", "table"}
    if unknown:
        raise _fail(source, sorted(map(str, unknown))[0], "unknown field (expected name, rate_hz, sites, table)")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise _fail(source, "name", "missing or not a string")
    rate = _number(data.get("rate_hz"), source, "rate_hz")
    if not RATE_HZ[0] <= rate <= RATE_HZ[1]:
        raise _fail(source, "rate_hz", f"must be {RATE_HZ[0]:g} to {RATE_HZ[1]:g} Hz, got {rate:g}")
    sites_data = data.get("sites")
    if not isinstance(sites_data, dict) or not sites_data:
        raise _fail(source, "sites", "missing or empty (a mapping of site name to quantities)")
    sites = []
    for site_name, quantities in sites_data.items():
        field = f"sites.{site_name}"
        if not isinstance(site_name, str) or not site_name.replace("_", "").replace("-", "").isalnum():
            raise _fail(source, field, "site names use letters, digits, '_' and '-' only")
        if not isinstance(quantities, dict) or not quantities:
            raise _fail(source, field, "needs at least one quantity (acc, gyr, quat, euler, mag)")
        channels: list[Channel] = []
        for quantity, spec in quantities.items():
            qfield = f"{field}.{quantity}"
            if quantity not in QUANTITY_AXES:
                raise _fail(source, qfield, f"unknown quantity (expected one of {', '.join(QUANTITY_AXES)})")
            if isinstance(spec, str):
                spec = {"axes": spec}
            if not isinstance(spec, dict) or "axes" not in spec:
                raise _fail(source, qfield, "give the axes, e.g. 'xyz' or {axes: xz, scale: 0.01}")
            extra = set(spec) - {"axes", "scale", "offset"}
            if extra:
                raise _fail(source, f"{qfield}.{sorted(map(str, extra))[0]}", "unknown field (expected axes, scale, offset)")
            axes = spec["axes"]
            axes = list(axes) if isinstance(axes, str) else axes
            allowed = QUANTITY_AXES[quantity]
            if not isinstance(axes, list) or not axes or any(a not in allowed for a in axes):
                raise _fail(source, f"{qfield}.axes", f"axes must be drawn from {''.join(allowed)}, got {quote(spec['axes'])}")
            if len(set(axes)) != len(axes):
                raise _fail(source, f"{qfield}.axes", "an axis is listed twice")
            if quantity in ("quat", "euler") and len(axes) != len(allowed):
                raise _fail(source, f"{qfield}.axes", f"an orientation needs all of {''.join(allowed)}")
            scales = _numbers(spec.get("scale"), len(axes), source, f"{qfield}.scale", 1.0)
            offsets = _numbers(spec.get("offset"), len(axes), source, f"{qfield}.offset", 0.0)
            given = sorted(zip(axes, scales, offsets), key=lambda t: allowed.index(t[0]))
            channels += [Channel(site_name, quantity, a, s, o) for a, s, o in given]
        if any(c.quantity == "quat" for c in channels) and any(c.quantity == "euler" for c in channels):
            raise _fail(source, field, "give the orientation once, as quat or as euler")
        sites.append(Site(site_name, tuple(channels)))
    channel_names = [c.name for s in sites for c in s.channels]
    return Layout(name=name, rate_hz=rate, sites=tuple(sites), table=_table(data.get("table"), channel_names, source))


def _table(data: Any, channels: list[str], source: str) -> TableFormat:
    if data is None:
        return TableFormat()
    if not isinstance(data, dict):
        raise _fail(source, "table", "a mapping with columns and time_scale")
    extra = set(data) - {"columns", "time_scale"}
    if extra:
        raise _fail(source, f"table.{sorted(map(str, extra))[0]}", "unknown field (expected columns, time_scale)")
    columns = data.get("columns", [])
    if not isinstance(columns, list) or any(not isinstance(c, str) for c in columns):
        raise _fail(source, "table.columns", "a list of column names in file order")
    if columns:
        named = [c for c in columns if c != SKIP]
        unknown = [c for c in named if c != "time" and c not in channels]
        if unknown:
            raise _fail(source, "table.columns", f"{quote(unknown[0])} is not 'time', '{SKIP}' or a channel of the sites")
        if len(set(named)) != len(named):
            raise _fail(source, "table.columns", "a column is named twice")
        missing = [c for c in ["time", *channels] if c not in named]
        if missing:
            raise _fail(source, "table.columns", f"{quote(missing[0])} has no column")
    scale = _numbers(data.get("time_scale"), 1, source, "table.time_scale", 1.0)[0]
    if not scale > 0:
        raise _fail(source, "table.time_scale", f"must be positive, got {scale}")
    return TableFormat(tuple(columns), scale)


def builtin_layouts() -> list[str]:
    return builtin_names("layouts")


def load_layout(spec: str | Path) -> Layout:
    """A layout from a YAML path or a built-in name such as ``technaid-5``."""
    return _parse(*load(spec, "layouts", "layout"))
