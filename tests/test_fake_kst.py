"""The KST 1.7 fake behaves as the server source does, seen through a raw socket client."""

from __future__ import annotations

import math
import socket
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import wait_until
from fake_kst import FakeKstServer, java_double, java_parse_double
from pipeline.runtime.robots.sim import MAX_SPEED

QUIET_S = 0.3  # how long "never answered" waits


class Client:
    """A raw line client: what a KST client writes, and the replies as they come."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.buffer = b""

    def send(self, *lines: str) -> None:
        """All ``lines`` in one write (so they reach the server in one packet)."""
        self.sock.sendall("".join(f"{line}\n" for line in lines).encode())

    def line(self, timeout: float = 2.0) -> str | None:
        """The next reply line, or None if none comes within ``timeout`` or the server closed."""
        deadline = time.monotonic() + timeout
        while b"\n" not in self.buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                return None
            if not data:
                return None
            self.buffer += data
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def ask(self, line: str, timeout: float = 2.0) -> str | None:
        self.send(line)
        return self.line(timeout)

    def closed_by_server(self) -> bool:
        """The server closed (or shut) the connection: the next read is the end of the stream."""
        self.sock.settimeout(2.0)
        return self.sock.recv(1) == b""

    def close(self) -> None:
        self.sock.close()


def unanswered(port: int) -> bool:
    """A new client connects to ``port`` but its getJointsPositions gets no reply."""
    late = Client(port)
    try:
        return late.ask("getJointsPositions", QUIET_S) is None
    finally:
        late.close()


def numbers(reply: str | None) -> tuple[float, ...]:
    assert reply is not None and reply.endswith("_"), reply
    return tuple(float(v) for v in reply[:-1].split("_"))


def jp(head: str, q: tuple[float, ...]) -> str:
    return head + "".join(f"{java_double(v)}_" for v in q)


def refused(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
    except ConnectionRefusedError:
        return True
    return False


@pytest.fixture
def fake():
    with FakeKstServer() as server:
        yield server


@pytest.fixture
def client(fake):
    c = Client(fake.port)
    yield c
    c.close()


@pytest.mark.parametrize("x, text", [
    (0.0, "0.0"), (-0.0, "-0.0"), (-1.5, "-1.5"), (1e-4, "1.0E-4"), (1.2345678901234567, "1.2345678901234567"),
    (0.001, "0.001"), (1e7, "1.0E7"), (9999999.0, "9999999.0"), (123456789.0, "1.23456789E8"), (100.0, "100.0"),
    (-2.5e-12, "-2.5E-12"), (1e22, "1.0E22"), (math.inf, "Infinity"), (-math.inf, "-Infinity"), (math.nan, "NaN"),
])
def test_java_double_formats_as_java(x, text):
    assert java_double(x) == text


@settings(derandomize=True, max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_java_double_round_trips_in_java_syntax(x):
    text = java_double(x)
    assert java_parse_double(text) == x and math.copysign(1, java_parse_double(text)) == math.copysign(1, x)
    assert "." in text and "e" not in text and "+" not in text
    assert ("E" in text) == (not 1e-3 <= abs(x) < 1e7 and x != 0)


@pytest.mark.parametrize("text, value", [
    ("1.5", 1.5), (" 2 ", 2.0), ("1e3", 1000.0), ("-.5", -0.5), ("3.", 3.0), ("1.0d", 1.0), ("2F", 2.0),
    ("0x1.8p1", 3.0), ("-Infinity", -math.inf),
])
def test_java_parse_double_accepts_java_syntax(text, value):
    assert java_parse_double(text) == value


@pytest.mark.parametrize("text", ["inf", "nan", "infinity", "1,5", "", "abc", "1e", "0x1.8", "1.0_", "NaNd"])
def test_java_parse_double_rejects_what_java_rejects(text):
    with pytest.raises(ValueError):
        java_parse_double(text)


def test_reader_commands_answer_during_a_ptp_and_main_loop_lines_are_lost(fake, client):
    target = (0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert client.ask("jRelVel_0.5_") == "done"
    assert client.ask(jp("jp_", target)) == "done"
    assert client.ask("doPTPinJS") == "done"
    assert wait_until(lambda: fake.mode == "ptp")
    client.send("jRelVel_0.2_")  # main loop: blocked in the PTP
    assert numbers(client.ask("getJointsPositions"))[0] < 0.3  # the reader answers, mid-motion
    client.send("handGuiding")
    assert client.ask(jp("jp_", (0.1,) * 7)) == "done"
    client.send("Eef_pos")
    assert client.line() == "done"  # the PTP's end: nothing for the three main-loop lines
    assert client.line(QUIET_S) is None
    assert fake.lost == ["jRelVel_0.2_", "handGuiding", "Eef_pos"]
    assert fake.rel_vel == 0.5 and fake.joints == pytest.approx(target) and fake.mode == "idle"
    assert fake.unknown == [] and fake.unsupported == []


def test_ptp_says_done_then_done_when_it_arrives_after_the_computed_time(fake, client):
    target = (0.0, 0.0, 0.0, 0.4, 0.0, -0.2, 0.0)
    duration = max(abs(t) / (0.5 * s) for t, s in zip(target, MAX_SPEED))  # joint 4: 0.35 s
    client.send("jRelVel_0.5_", jp("jpJP_", target))  # jRelVel then a reader line, in one packet:
    assert numbers(client.line()) == (0.0,) * 7  # jpJP_ replies the joints; jRelVel was overwritten
    assert fake.lost == ["jRelVel_0.5_"] and fake.rel_vel is None
    assert client.ask("jRelVel_0.5_") == "done"
    start = time.monotonic()
    assert client.ask("doPTPinJS") == "done"
    assert client.line(duration + 2.0) == "done"
    took = time.monotonic() - start
    assert 0.8 * duration <= took <= duration + 1.5
    assert fake.joints == pytest.approx(target)
    times = [t for t, _ in fake.trajectory]
    assert times == sorted(times) and len(times) >= 5 and fake.last_moved() == times[-1]


def test_a_ptp_without_jrelvel_is_refused_with_nak(fake, client):
    assert client.ask(jp("jp_", (0.2,) + (0.0,) * 6)) == "done"
    assert client.ask("doPTPinJS") == "done"
    assert client.line() == "nak"
    assert fake.joints == (0.0,) * 7


def test_the_servo_loop_follows_jf_targets_within_the_speed_limits_and_holds(fake, client):
    assert client.ask("startDirectServoJoints") == "done"
    assert wait_until(lambda: fake.mode == "servo")
    target = (0.25, -0.2, 0.0, 0.3, 0.0, 0.0, 0.1)
    client.send(jp("jf_", target))  # no reply in the fast mode
    assert wait_until(lambda: max(abs(a - b) for a, b in zip(fake.joints, target)) < 1e-3)
    time.sleep(0.2)
    assert fake.joints == pytest.approx(target, abs=1e-3) and fake.mode == "servo"
    for (t0, q0), (t1, q1) in zip(fake.trajectory, fake.trajectory[1:]):
        for a, b, speed in zip(q0, q1, MAX_SPEED):
            assert abs(b - a) <= speed * (t1 - t0) + 1e-12
    assert client.line(0.05) is None
    assert client.ask("stopDirectServoJoints") == "done"
    assert wait_until(lambda: fake.mode == "idle")
    client.send(jp("jf_", (0.0,) * 7))
    moved = fake.last_moved()
    time.sleep(0.1)
    assert fake.last_moved() == moved  # the loop has ended: a new target moves nothing
    assert client.ask("getJointsPositions") is not None


def test_servo_starts_from_where_the_arm_is_not_from_an_earlier_jp(client, fake):
    fake.joints = (0.1,) * 7
    assert client.ask(jp("jp_", (0.5,) * 7)) == "done"
    assert client.ask("startDirectServoJoints") == "done"
    time.sleep(0.1)
    assert fake.joints == (0.1,) * 7  # jpos was reset to the current joints: the arm holds
    assert client.ask("stopDirectServoJoints") == "done"


def test_a_main_loop_line_during_servo_waits_and_the_next_line_overwrites_it(fake, client):
    assert client.ask("startDirectServoJoints") == "done"
    assert client.ask("jRelVel_0.7_", QUIET_S) is None  # the main loop is in the servo loop
    assert client.ask("stopDirectServoJoints") == "done"
    assert client.line(QUIET_S) is None and fake.rel_vel is None
    assert fake.lost == ["jRelVel_0.7_"]


def test_without_the_servoing_option_start_gives_done_then_nak():
    with FakeKstServer(servoing=False) as fake:
        c = Client(fake.port)
        assert c.ask("startDirectServoJoints") == "done"
        assert c.line() == "nak"
        assert fake.mode == "idle"
        c.close()


def test_a_fault_ends_a_ptp_with_nak_and_the_servo_loop_silently(fake, client):
    assert client.ask("jRelVel_0.1_") == "done"
    assert client.ask(jp("jp_", (1.0,) + (0.0,) * 6)) == "done"
    assert client.ask("doPTPinJS") == "done"
    assert wait_until(lambda: fake.joints[0] > 0.01)
    fake.fault()
    assert client.line() == "nak"
    stopped = fake.joints
    assert 0 < stopped[0] < 1.0 and fake.mode == "idle"
    assert client.ask("startDirectServoJoints") == "done"
    assert wait_until(lambda: fake.mode == "servo")
    client.send(jp("jf_", (0.0,) * 7))
    assert wait_until(lambda: fake.joints[0] < stopped[0])
    fake.fault()
    assert wait_until(lambda: fake.mode == "idle")
    assert client.line(QUIET_S) is None  # nothing said
    assert fake.joints[0] > 0.0


def test_a_second_client_connects_but_is_never_answered(fake, client):
    assert client.ask("getJointsPositions") is not None
    assert unanswered(fake.port)  # accepted by the kernel's backlog, never by the app
    client.close()  # the first leaves without end: the app goes on, alone
    assert unanswered(fake.port)
    assert not fake.ended and fake.connections == 1


def test_a_dropped_link_leaves_the_app_listening_but_deaf(fake, client):
    assert client.ask("getJointsPositions") is not None  # accepted
    fake.drop()
    assert client.closed_by_server()
    assert unanswered(fake.port)
    assert not fake.ended and fake.connections == 1


def test_after_end_the_app_ends_and_connects_are_refused(fake, client):
    client.send("end")
    assert client.closed_by_server()
    assert wait_until(lambda: fake.ended)
    assert refused(fake.port)


def test_any_line_starting_with_end_ends_the_app(fake, client):
    client.send("endHandGuiding")
    assert wait_until(lambda: fake.ended)
    assert refused(fake.port)


def test_restart_gives_a_fresh_app_on_the_same_port(fake, client):
    fake.joints = (0.2,) * 7
    assert client.ask("jRelVel_0.3_") == "done"
    port = fake.port
    fake.stop_app()
    assert fake.ended and refused(port)
    fake.restart()
    assert fake.port == port and not fake.ended and fake.rel_vel is None
    c = Client(port)
    assert numbers(c.ask("getJointsPositions")) == (0.2,) * 7  # the arm stays where it was
    assert c.ask("jRelVel_0.4_") == "done"
    assert c.ask("doPTPinJS") == "done"
    assert c.line() == "done"  # jpos starts at zeros again
    assert fake.joints == (0.0,) * 7 and fake.connections == 2
    c.close()


def test_unknown_lines_are_recorded_and_never_answered(fake, client):
    client.send("stopMotion", "startHandGuiding", "Eef_pos ", "jpx_1_", "")
    assert client.line(QUIET_S) is None
    assert client.ask("jRelVel_0.5_") == "done"  # it overwrote the unknown line: nothing lost
    assert fake.unknown == ["stopMotion", "startHandGuiding", "Eef_pos ", "jpx_1_", ""]
    assert fake.lost == [] and fake.unsupported == []


def test_known_but_unimplemented_commands_are_recorded_as_unsupported(fake, client):
    client.send("Torques_ext_J", "blueOn")
    assert client.line(QUIET_S) is None
    assert fake.unsupported == ["Torques_ext_J", "blueOn"] and fake.unknown == []


def test_a_malformed_number_kills_the_reader(fake, client):
    assert client.ask(jp("jp_", (0.1,) * 7)) == "done"
    client.send("jp_0.2_inf_0_0_0_0_0_", "getJointsPositions")  # Python's repr of inf: not Java's
    assert client.line(QUIET_S) is None
    client.send("getJointsPositions")
    assert client.line(QUIET_S) is None
    assert fake.received[-1].startswith("jp_0.2_inf")  # nothing after it was read
    assert not fake.ended


def test_an_accept_timeout_ends_the_app():
    with FakeKstServer(accept_timeout_s=0.2) as fake:
        assert wait_until(lambda: fake.ended)
        assert refused(fake.port) and fake.connections == 0


def test_eef_pos_is_the_flange_in_mm_and_rad(fake, client):
    x, y, z, a, b, c = numbers(client.ask("Eef_pos"))
    assert (x, y) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert z == pytest.approx(1266.0, abs=0.5)  # 0.34 + 0.4 + 0.4 + 0.126 m, all joints at 0


def test_replies_are_delayed_in_order_and_crlf_lines_are_read():
    with FakeKstServer(delay_s=0.2) as fake:
        c = Client(fake.port)
        start = time.monotonic()
        c.sock.sendall(b"jRelVel_0.5_\r\n")
        assert c.line() == "done"
        assert time.monotonic() - start >= 0.2
        c.sock.sendall(b"jp_0_0_0_0_0_0_0.1_\r")
        c.sock.sendall(b"\ngetJointsPositions\r\n")
        assert c.line() == "done" and numbers(c.line()) == (0.0,) * 7
        assert fake.received == ["jRelVel_0.5_", "jp_0_0_0_0_0_0_0.1_", "getJointsPositions"]
        c.close()


def test_inject_writes_raw_text_to_the_client(fake, client):
    assert client.ask("getJointsPositions") is not None
    fake.inject("%%#!\n")
    assert client.line() == "%%#!"
