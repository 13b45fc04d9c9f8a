"""Who may reach the runtime's servers (the PRTM socket, the screen): one rule for both.

A server on a loopback address is the cell PC's own business; on any other address it is
reachable from the network, so it needs a shared token, checked on every connection or request.
"""

from __future__ import annotations

import hmac
import ipaddress
import socket

from pipeline.errors import UserError


def is_loopback(host: str) -> bool:
    """``host`` (an address, or a name every address of which is loopback) stays on this machine."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    if host == "localhost":
        return True
    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(host, None)}
    except OSError:
        return False
    return bool(addresses) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses)


def check_bind(host: str, token: str | None, what: str) -> None:
    """Loopback binds are free; any other address needs a non-empty token (one clear line otherwise)."""
    if not token and not is_loopback(host):
        raise UserError(f"{what} on {host} would be reachable from the network: give it a shared token, "
                        "or bind to 127.0.0.1")


def token_ok(given: object, token: str) -> bool:
    """``given`` is the token (compared in constant time; anything not text is wrong)."""
    return isinstance(given, str) and hmac.compare_digest(given.encode(), token.encode())
