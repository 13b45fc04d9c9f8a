"""ROS 2 message definitions and their CDR encoding, for the few types hri records.

Messages are XCDR1 little-endian, as ROS 2 writes them: a 4-byte encapsulation header
then the fields, each aligned to its own size relative to the end of that header. The
Imu layout is fixed once the frame id is known, which is what makes the fast reader fast.
"""

from __future__ import annotations

import struct

import numpy as np

SEP = "=" * 80

_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_VECTOR3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"


def _definition(body: str, *deps: str) -> bytes:
    return "\n".join([body, *(f"{SEP}\n{d}" for d in deps)]).encode() + b"\n"


IMU = "sensor_msgs/msg/Imu"
MAG = "sensor_msgs/msg/MagneticField"
POINT = "geometry_msgs/msg/PointStamped"
ANNOTATION = "hri_msgs/msg/Annotation"

DEFINITIONS: dict[str, bytes] = {
    IMU: _definition(
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
        _HEADER, _TIME, _QUAT, _VECTOR3,
    ),
    MAG: _definition(
        "std_msgs/Header header\ngeometry_msgs/Vector3 magnetic_field\nfloat64[9] magnetic_field_covariance",
        _HEADER, _TIME, _VECTOR3,
    ),
    POINT: _definition("std_msgs/Header header\ngeometry_msgs/Point point", _HEADER, _TIME, _POINT),
    ANNOTATION: _definition(
        "# A labelled span of a session: a prompted protocol step or simulator ground truth.\n"
        "string label\nstring kind\nint32 repetition\n"
        "builtin_interfaces/Time start\nbuiltin_interfaces/Time stop",
        _TIME,
    ),
}

CDR_LE = b"\x00\x01\x00\x00"


def header_bytes(frame_id: str) -> tuple[bytes, int]:
    """The constant part after the stamp (frame id) and where the float64 block starts.

    Offsets are relative to the start of the message, encapsulation header included.
    """
    name = frame_id.encode() + b"\x00"
    head = struct.pack("<I", len(name)) + name
    end = 4 + 8 + len(head)
    pad = (-(end - 4)) % 8
    return head + b"\x00" * pad, end + pad


def imu_dtype(frame_id: str) -> np.dtype:
    """A numpy record for one whole Imu message with this frame id (fixed size)."""
    _, start = header_bytes(frame_id)
    return np.dtype({
        "names": ["sec", "nanosec", "orientation", "orientation_cov", "gyr", "gyr_cov", "acc", "acc_cov"],
        "formats": ["<i4", "<u4", ("<f8", 4), ("<f8", 9), ("<f8", 3), ("<f8", 9), ("<f8", 3), ("<f8", 9)],
        "offsets": [4, 8, start, start + 32, start + 104, start + 128, start + 200, start + 224],
        "itemsize": start + 296,
    })


def vector_dtype(frame_id: str, width: int, covariance: bool) -> np.dtype:
    """PointStamped (3, no covariance) and MagneticField (3 + 9 covariance) records."""
    _, start = header_bytes(frame_id)
    names, formats, offsets = ["sec", "nanosec", "v"], ["<i4", "<u4", ("<f8", width)], [4, 8, start]
    if covariance:
        names.append("cov"), formats.append(("<f8", 9)), offsets.append(start + 8 * width)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": start + 8 * width + (72 if covariance else 0)})


def encode_records(dtype: np.dtype, frame_id: str, records: np.ndarray) -> list[bytes]:
    """Serialise filled records of ``dtype`` into complete CDR messages, one bytes per row."""
    raw = np.zeros(len(records), dtype=dtype)
    for name in dtype.names:
        raw[name] = records[name]
    head, start = header_bytes(frame_id)
    blob = np.frombuffer(raw.tobytes(), np.uint8).reshape(len(raw), dtype.itemsize).copy()
    blob[:, :4] = np.frombuffer(CDR_LE, np.uint8)
    blob[:, 12:start] = np.frombuffer(head, np.uint8)
    return [row.tobytes() for row in blob]


def split_ns(ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ns = np.asarray(ns, dtype=np.int64)
    return ns // 1_000_000_000, ns % 1_000_000_000


def _string(value: str, buf: bytearray) -> None:
    while len(buf) % 4:
        buf.append(0)
    data = value.encode() + b"\x00"
    buf += struct.pack("<I", len(data)) + data


def encode_annotation(label: str, kind: str, repetition: int, start_ns: int, stop_ns: int) -> bytes:
    buf = bytearray(CDR_LE)
    body = bytearray()
    _string(label, body)
    _string(kind, body)
    while len(body) % 4:
        body.append(0)
    body += struct.pack("<iiIiI", repetition, *divmod(start_ns, 1_000_000_000), *divmod(stop_ns, 1_000_000_000))
    return bytes(buf + body)


_TAIL = struct.Struct("<iiIiI")  # repetition, start, stop


def decode_annotation(data: bytes) -> tuple[str, str, int, int, int]:
    """(label, kind, repetition, start_ns, stop_ns); ``ValueError`` saying what is wrong with a malformed message."""
    if data[:4] != CDR_LE:
        raise ValueError("not little-endian CDR")
    pos = 4

    def string(what: str) -> str:
        nonlocal pos
        pos += (-(pos - 4)) % 4
        if pos + 4 > len(data):
            raise ValueError(f"ends before its {what}")
        (n,) = struct.unpack_from("<I", data, pos)
        if n < 1 or pos + 4 + n > len(data) or data[pos + 3 + n] != 0:
            raise ValueError(f"its {what} runs past the message or lacks its closing NUL")
        try:
            value = data[pos + 4: pos + 3 + n].decode()
        except UnicodeDecodeError:
            raise ValueError(f"its {what} is not UTF-8 text") from None
        pos += 4 + n
        return value

    label, kind = string("label"), string("kind")
    pos += (-(pos - 4)) % 4
    if pos + _TAIL.size > len(data):
        raise ValueError("ends before its repetition and times")
    rep, s_sec, s_ns, e_sec, e_ns = _TAIL.unpack_from(data, pos)
    return label, kind, rep, s_sec * 1_000_000_000 + s_ns, e_sec * 1_000_000_000 + e_ns
