"""A raw peer of the PRTM's TCP socket, for tests that send it lines no ``GestureClient`` would."""

from __future__ import annotations

import io
import json
import socket

from pipeline.runtime.link import PrtmServer


def connect(server: PrtmServer, authorise: bool = True) -> tuple[socket.socket, io.BufferedReader]:
    """A raw connection to ``server`` (that has sent its token, if ``authorise``), and its reader."""
    raw = socket.create_connection(server.address, timeout=5)
    reader = raw.makefile("rb")
    if authorise:
        raw.sendall(json.dumps({"token": server.token}).encode() + b"\n")
        assert json.loads(reader.readline()) == {"ok": True}
    return raw, reader


def closed(reader: io.BufferedReader) -> bool:
    """The server closed the connection: an end of file, or a reset when it left input unread."""
    try:
        return reader.readline() == b""
    except ConnectionResetError:
        return True
