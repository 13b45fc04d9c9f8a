"""How the runtime's TCP servers (the PRTM socket, the screen) hold their connections.

One daemon thread per connection, and never more than ``max_connections`` at once: a connection
beyond the cap is closed at once, so a flood of idle clients cannot pile up threads. Every
connection reads with an ``idle_s`` timeout, so a silent one frees its slot. A connection whose
thread cannot start (``RuntimeError: can't start new thread``) is closed and counted like one
over the cap, and the accept loop goes on: one connection's failure never ends the server.
"""

from __future__ import annotations

import socket
import socketserver
import sys
import threading

from pipeline.errors import UserError


class CappedServer(socketserver.ThreadingMixIn, socketserver.TCPServer):
    """A threading TCP server with a connection cap and idle timeouts, served by ``start()``.

    Mix it in front of a server class (``HTTPServer``) for its protocol. ``refused`` counts the
    connections closed for the cap or a thread that would not start."""

    daemon_threads = True  # and so never kept in a list: a finished thread is gone
    allow_reuse_address = True
    # The listen backlog: clients that arrive while the accept thread cannot run (a busy PC,
    # the GIL) wait in the kernel's queue instead of waiting for a SYN retransmit.
    request_queue_size = 128

    def __init__(self, address: tuple[str, int], handler: type, what: str, max_connections: int, idle_s: float):
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self.max_connections, self.idle_s = max_connections, idle_s
        self.active = self.refused = 0
        self._count = threading.Lock()
        self._thread: threading.Thread | None = None
        try:
            super().__init__(address, handler)
        except OSError as e:
            raise UserError(f"cannot serve {what} on {address[0]}:{address[1]}: {e.strerror or e}") from None

    def start(self, name: str) -> None:
        """Serve in a daemon thread (``stop()`` waits one poll at most)."""
        self._thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.05}, name=name,
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop accepting and close the listening socket; the connections end on their own."""
        if self._thread is not None:
            self.shutdown()
            self._thread.join()
        self.server_close()

    def process_request(self, request: socket.socket, client_address: tuple) -> None:
        with self._count:
            taken = self.active < self.max_connections
            if taken:
                self.active += 1
        if not taken:
            self._refuse(request)
            return
        request.settimeout(self.idle_s)
        try:
            super().process_request(request, client_address)
        except RuntimeError:  # the thread would not start: this connection goes, the server stays
            self._release()
            self._refuse(request)

    def process_request_thread(self, request: socket.socket, client_address: tuple) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._release()

    def handle_error(self, request: socket.socket, client_address: tuple) -> None:
        """A client that hangs up or goes silent is normal, not an error worth a traceback."""
        if not isinstance(sys.exc_info()[1], (ConnectionError, TimeoutError)):
            super().handle_error(request, client_address)

    def _refuse(self, request: socket.socket) -> None:
        with self._count:
            self.refused += 1
        self.shutdown_request(request)

    def _release(self) -> None:
        with self._count:
            self.active -= 1
