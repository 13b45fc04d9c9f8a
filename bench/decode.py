"""Decode speed: hri's reader against mcap-ros2-support's generic decoder, on one file.

    .venv/bin/python bench/decode.py                 # 20-minute synthetic technaid-5 session
    .venv/bin/python bench/decode.py --minutes 5 --repeat 3
    .venv/bin/python bench/decode.py --sim           # a simulated session (pipeline.sim), if present

The synthetic session is the test suite's (``pipeline/recording/synthetic.py``): 5 IMUs at 25 Hz with
unit quaternions, gravity in acc and gyro noise, UWB at 10 Hz, an annotation every 2 s,
written with ``RecordingWriter`` once into a temporary directory. Both readers run on the
same file; each is timed ``--repeat`` times (best and median). The generic decoder touches
every decoded message (one field read) so nothing is left lazy. Prints figures; never fails.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path



def synthetic(path: Path, minutes: float) -> str:
    from pipeline.recording.synthetic import write_recording

    write_recording(path, "technaid-5", seconds=minutes * 60, seed=0, batch_frames=5)
    return f"synthetic technaid-5, {minutes:g} min at 25 Hz + UWB 10 Hz + annotations"


def simulated(path: Path, subject: str, protocol: str) -> str:
    from pipeline.protocol import load_protocol
    from pipeline.recorder import record_session
    from pipeline.recording.writer import RecordingWriter
    from pipeline.sim.source import SimSource

    src = SimSource(subject, seed=0)
    proto = load_protocol(protocol)
    src.connect()
    try:
        with RecordingWriter(path, src.layout, {"subject": subject, "protocol": proto.name, "source": src.name}) as w:
            record_session(src, proto, w)
    finally:
        src.close()
    return f"simulated subject {subject}, protocol {proto.name}"


def hri_read(path: Path) -> int:
    from pipeline.recording.reader import read_recording

    rec = read_recording(path)
    return sum(len(b) for b in rec.imu.values()) + len(rec.uwb) + len(rec.annotations)


def generic_read(path: Path) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    n = 0
    with open(path, "rb") as f:
        for _schema, _channel, _message, ros in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            getattr(ros, "header", ros)  # touch it
            n += 1
    return n


def timed(fn, path: Path, repeat: int) -> tuple[list[float], int]:
    times, count = [], 0
    for _ in range(repeat):
        t = time.perf_counter()
        count = fn(path)
        times.append(time.perf_counter() - t)
    return times, count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=20.0, help="length of the synthetic session")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per reader")
    ap.add_argument("--sim", action="store_true", help="use a simulated session (pipeline.sim) instead")
    ap.add_argument("--subject", default="C", help="--sim: subject A-G")
    ap.add_argument("--protocol", default="full", help="--sim: protocol name or YAML")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="hri-bench-") as tmp:
        path = Path(tmp) / "session.mcap"
        t = time.perf_counter()
        if args.sim:
            try:
                what = simulated(path, args.subject, args.protocol)
            except ImportError as exc:
                print(f"--sim: the simulator is not available ({exc}); run without --sim")
                return
        else:
            what = synthetic(path, args.minutes)
        built = time.perf_counter() - t
        size = path.stat().st_size
        hri_read(path)  # warm: imports, page cache
        generic_read(path)
        hri_times, n_hri = timed(hri_read, path, args.repeat)
        gen_times, n_gen = timed(generic_read, path, args.repeat)

    print(f"file      {what}: {size / 1e6:.1f} MB, written in {built:.1f} s")
    print(f"messages  {n_gen} (hri reader returned {n_hri} frames + fixes + annotations)")
    print(f"hri read_recording        best {min(hri_times) * 1e3:9.1f} ms   median {statistics.median(hri_times) * 1e3:9.1f} ms")
    print(f"mcap_ros2 generic decode  best {min(gen_times) * 1e3:9.1f} ms   median {statistics.median(gen_times) * 1e3:9.1f} ms")
    print(f"ratio     {min(gen_times) / min(hri_times):.1f}x (best)   {statistics.median(gen_times) / statistics.median(hri_times):.1f}x (median)"
          f"   [{args.repeat} runs each]")
    print(f"per msg   hri {min(hri_times) / n_gen * 1e9:.0f} ns   generic {min(gen_times) / n_gen * 1e9:.0f} ns")


if __name__ == "__main__":
    main()
