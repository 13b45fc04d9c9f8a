"""Who may reach the runtime's servers: tokens, and the names the screen answers to.

The PRTM's TCP socket always wants a token (``link.py``). The screen on a loopback address is
the cell PC's own business; on any other address it is reachable from the network, so it needs
a shared token, checked on every request. Either way it answers only requests that name this
machine's loopback (or its bind) as their ``Host``: a web page whose own name was rebound to
127.0.0.1 (DNS rebinding) sends that name, and so cannot read the robot's state.
"""

from __future__ import annotations

import hmac
import ipaddress
import re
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


#: An HTTP ``Host``: a name or an address (IPv6 in brackets), and an optional port.
_HOST = re.compile(r"(\[[0-9A-Fa-f:.]+\]|[^\[\]:/@\s]+)(?::[0-9]{1,5})?")


def host_ok(hosts: list[str], bind: str) -> bool:
    """``hosts`` (a request's Host headers) is one that names 127.0.0.1, localhost, [::1] or ``bind``."""
    match = _HOST.fullmatch(hosts[0]) if len(hosts) == 1 else None
    return match is not None and match[1].strip("[]").lower() in {"127.0.0.1", "localhost", "::1", bind.lower()}


def check_bind(host: str, token: str | None, what: str) -> None:
    """Loopback binds are free; any other address needs a non-empty token (one clear line otherwise)."""
    if not token and not is_loopback(host):
        raise UserError(f"{what} on {host} would be reachable from the network: give it a shared token, "
                        "or bind to 127.0.0.1")


def token_ok(given: object, token: str) -> bool:
    """``given`` is the token (compared in constant time; anything not text is wrong)."""
    return isinstance(given, str) and hmac.compare_digest(given.encode(), token.encode())
