"""Table import and export: CSV or Parquet with ``time`` in seconds and one column per channel.

Columns are named ``<site>.<quantity>.<axis>`` (DESIGN.md, table contract) and hold the
layout's units: raw counts for a device with ``scale``/``offset``, SI otherwise. Import
applies ``si = raw * scale + offset``; export inverts it, so import then export gives
back the table. Annotation tables have ``start,stop,label[,kind,repetition]`` in seconds.

Parquet columns are typed, and a type that is not a number is not guessed at: booleans
and dates are refused (pandas would read them as 0/1 and as nanoseconds since 1970), and
durations (timedelta) are read as seconds, which the import report says. Times must
fit a nanosecond stamp: within about 292 years (9.2e9 s) of 1970.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import UserError, clip
from pipeline.fileio import write_new
from pipeline.frames import QUANTITY_AXES, Annotation, Batch, ImuBatch
from pipeline.layout import SKIP, Layout
from pipeline.recording.reader import Recording
from pipeline.rotations import euler_to_quat

_MAX_LISTED = 5
MAX_TIME_S = (2**63 - 1) / 1e9  # an int64 of nanoseconds: the year 2262


def _pandas() -> Any:
    try:
        import pandas
    except ImportError:
        raise UserError("table import/export needs pandas and pyarrow: pip install 'hri[train]'") from None
    return pandas


def _rows(mask: np.ndarray, first_line: int) -> str:
    """Human row numbers (file lines for CSV: the header is line 1)."""
    idx = np.flatnonzero(mask)
    shown = ", ".join(str(i + first_line) for i in idx[:_MAX_LISTED])
    return shown + (f" and {len(idx) - _MAX_LISTED} more" if len(idx) > _MAX_LISTED else "")


def read_table(path: str | Path, layout: Layout | None = None) -> tuple[Any, int, str]:
    """A table as a DataFrame of strings-or-numbers, the line number of its first row, and its kind.

    A CSV is headed by its column names, unless ``layout``'s ``table`` section names them:
    then it has no header, is read by position ('-' columns dropped) and its time column
    is converted to seconds.
    """
    pd = _pandas()
    path = Path(path)
    if not path.is_file():
        raise UserError(f"table not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise UserError(f"{path}: tables are .csv or .parquet")
    fmt = layout.table if layout is not None and suffix == ".csv" and layout.table.columns else None
    try:
        if suffix == ".parquet":
            return _typed(pd.read_parquet(path), path), 0, "row"
        df = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True, header=None if fmt else "infer")
    except (ValueError, OSError) as exc:
        raise UserError(f"{path}: cannot read the table ({str(exc).splitlines()[0]})") from None
    except pd.errors.ParserError as exc:
        raise UserError(f"{path}: not a valid CSV table ({str(exc).splitlines()[0]})") from None
    if fmt is None:
        return df, 2, "line"
    if df.shape[1] != len(fmt.columns):
        raise UserError(f"{path}: {df.shape[1]} columns, but layout {layout.name!r} describes {len(fmt.columns)} "
                        f"({', '.join(fmt.columns[:3])}, ...)")
    df.columns = list(fmt.columns)
    df = df.drop(columns=SKIP, errors="ignore")
    seconds, text = numbers(df, "time")
    if not text.any():  # else the import names the text cells
        df["time"] = seconds * fmt.time_scale
    return df, 1, "line"


def _typed(df: Any, path: Path) -> Any:
    """``df`` if none of its columns holds booleans or dates, which no channel or time is."""
    pd = _pandas()
    for name, dtype in df.dtypes.items():
        if pd.api.types.is_bool_dtype(dtype):
            raise UserError(f"{path}: column '{clip(str(name), 100)}' holds true/false values, not numbers; "
                            "write the values the sensor measured (as numbers)")
        if pd.api.types.is_datetime64_any_dtype(dtype):
            raise UserError(f"{path}: column '{clip(str(name), 100)}' holds dates ({dtype}); hri reads time in seconds: "
                            "write seconds since the first row, or since 1970 (e.g. time.astype('int64') / 1e9)")
    return df


def is_duration(df: Any, column: str) -> bool:
    """Whether ``column`` holds durations (timedelta), which :func:`numbers` reads as seconds."""
    return _pandas().api.types.is_timedelta64_dtype(df[column].dtype)


def numbers(df: Any, column: str) -> tuple[np.ndarray, np.ndarray]:
    """A column as floats (NaN where a cell is empty or not a number) and where it held text
    that is not a number (empty and "nan" cells are NaN, not text). Durations are seconds."""
    pd = _pandas()
    raw = df[column]
    if is_duration(df, column):
        return raw.dt.total_seconds().to_numpy(dtype=float), np.zeros(len(raw), bool)
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    textual = raw.dtype == object or pd.api.types.is_string_dtype(raw.dtype)  # pandas 3 reads dtype=str as "str"
    blank = raw.astype(str).str.strip().str.lower().isin(["nan", ""]).to_numpy() if textual else np.ones(len(values), bool)
    return values, np.isnan(values) & ~blank


def _numeric(df: Any, column: str, path: Path, first: int, unit: str) -> np.ndarray:
    values, text = numbers(df, column)
    if text.any():
        raise UserError(f"{path}: column '{column}' has text that is not a number at {unit} {_rows(text, first)}")
    if not np.isfinite(values).all():
        raise UserError(f"{path}: column '{column}' has NaN, Inf or empty cells at {unit} {_rows(~np.isfinite(values), first)}")
    return values


def stamps_ns(seconds: np.ndarray, column: str, path: Path, first: int, unit: str) -> np.ndarray:
    """Seconds as int64 nanoseconds; times outside [0, ``MAX_TIME_S``) are refused: beyond it the
    nanoseconds wrap, and an MCAP stamp (uint64) cannot be negative."""
    beyond = ~((seconds >= 0) & (seconds < MAX_TIME_S))
    if beyond.any():
        raise UserError(f"{path}: column '{column}' has times outside 0 to {MAX_TIME_S:.3g} s (a nanosecond stamp "
                        f"ends in 2262) at {unit} {_rows(beyond, first)}; times are in seconds")
    return np.round(seconds * 1e9).astype(np.int64)


def import_table(path: str | Path, layout: Layout, table: tuple[Any, int, str] | None = None) -> Batch:
    """Read a table (or take ``read_table``'s result) into one Batch of SI frames; every check names the column and rows."""
    path = Path(path)
    df, first, unit = table if table is not None else read_table(path, layout)
    if "time" not in df.columns:
        raise UserError(f"{path}: no 'time' column (seconds)")
    wanted = {c.name for c in layout.channels}
    extra = [c for c in df.columns if c != "time" and c not in wanted]
    missing = [c.name for c in layout.channels if c.name not in df.columns]
    if missing:
        raise UserError(f"{path}: layout {layout.name!r} expects column '{missing[0]}', which the table lacks"
                        + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    if extra:
        raise UserError(f"{path}: column '{extra[0]}' is not a channel of layout {layout.name!r}"
                        f" (its columns are {', '.join(sorted(wanted)[:4])}, ...)")
    if len(df) == 0:
        raise UserError(f"{path}: the table has no rows")
    stamp = stamps_ns(_numeric(df, "time", path, first, unit), "time", path, first, unit)
    step = np.diff(stamp)  # in whole nanoseconds: times closer than that would be one stamp
    if (step == 0).any():
        raise UserError(f"{path}: duplicate times at {unit} {_rows(np.r_[False, step == 0], first)}")
    if (step < 0).any():
        raise UserError(f"{path}: time goes backwards at {unit} {_rows(np.r_[False, step < 0], first)}")
    imu = []
    for site in layout.sites:
        full: dict[str, np.ndarray] = {}
        for quantity in site.quantities:
            arr = np.full((len(df), len(QUANTITY_AXES[quantity])), np.nan)
            for c in (c for c in site.channels if c.quantity == quantity):
                arr[:, c.index] = _numeric(df, c.name, path, first, unit) * c.scale + c.offset
            full[quantity] = arr
        if "euler" in full:
            full["quat"] = euler_to_quat(full.pop("euler"))
        if "quat" in full:
            norm = np.linalg.norm(full["quat"], axis=1)
            if (norm < 1e-6).any():
                raise UserError(f"{path}: site {site.name}: zero quaternion at {unit} {_rows(norm < 1e-6, first)}")
        imu.append(ImuBatch(site.name, stamp, stamp.copy(), full.get("quat"), full.get("gyr"), full.get("acc"), full.get("mag")))
    return Batch(imu=tuple(imu))


def import_annotations(path: str | Path, start_ns: int, stop_ns: int) -> tuple[Annotation, ...]:
    """Annotations ``start,stop,label[,kind,repetition]``; each must lie inside the recording."""
    path = Path(path)
    df, first, unit = read_table(path)
    for col in ("start", "stop", "label"):
        if col not in df.columns:
            raise UserError(f"{path}: annotation tables need columns start, stop, label (missing '{col}')")
    start = _numeric(df, "start", path, first, unit)
    stop = _numeric(df, "stop", path, first, unit)
    if (stop < start).any():
        raise UserError(f"{path}: stop before start at {unit} {_rows(stop < start, first)}")
    s_ns, e_ns = (stamps_ns(v, c, path, first, unit) for v, c in ((start, "start"), (stop, "stop")))
    # Seconds in float64 carry ~0.1 µs at epoch scale: an annotation that starts on the first
    # frame may round a nanosecond before it. Outside means by more than a microsecond.
    slack = 1_000
    outside = (s_ns < start_ns - slack) | (e_ns > stop_ns + slack)
    if outside.any():
        raise UserError(f"{path}: annotation outside the recording ({start_ns / 1e9:.3f} s to {stop_ns / 1e9:.3f} s) "
                        f"at {unit} {_rows(outside, first)}")
    labels = df["label"].astype(str).tolist()
    kinds = df["kind"].astype(str).tolist() if "kind" in df.columns else [
        "sg" if x.startswith("SG") else "dg" if x.startswith("DG") else "event" for x in labels]
    reps = _numeric(df, "repetition", path, first, unit).astype(int).tolist() if "repetition" in df.columns else [0] * len(df)
    return tuple(Annotation(lb, k, r, int(a), int(b)) for lb, k, r, a, b in zip(labels, kinds, reps, s_ns.tolist(), e_ns.tolist()))


def recording_table(rec: Recording) -> Any:
    """The recording as a DataFrame in the layout's units, one row per device stamp."""
    pd = _pandas()
    stamps = np.unique(np.concatenate([b.stamp_ns for b in rec.imu.values()] or [np.empty(0, np.int64)]))
    columns: dict[str, np.ndarray] = {"time": stamps / 1e9}
    for site in rec.layout.sites:
        names, values = rec.values(site.name)
        rows = np.searchsorted(stamps, rec.imu[site.name].stamp_ns)
        for j, c in enumerate(site.channels):
            col = np.full(len(stamps), np.nan)
            col[rows] = (values[:, j] - c.offset) / c.scale
            columns[names[j]] = col
    return pd.DataFrame(columns)


def annotation_table(rec: Recording) -> Any:
    pd = _pandas()
    return pd.DataFrame({
        "start": [a.start_ns / 1e9 for a in rec.annotations], "stop": [a.stop_ns / 1e9 for a in rec.annotations],
        "label": [a.label for a in rec.annotations], "kind": [a.kind for a in rec.annotations],
        "repetition": [a.repetition for a in rec.annotations],
    })


def write_table(df: Any, out: str | Path, option: str = "--out") -> Path:
    """Write CSV or Parquet to a temporary name, then link it into place; never overwrite
    (an error names ``option``, the one that gave ``out``)."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise UserError(f"{out}: export writes .csv or .parquet")
    if suffix == ".csv":
        return write_new(out, lambda tmp: df.to_csv(tmp, index=False, float_format="%.17g"), option)
    return write_new(out, lambda tmp: df.to_parquet(tmp, index=False), option)
