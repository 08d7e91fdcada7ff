"""Who may reach the operator station: its own page, sent to an address it serves, with its secret.

A browser runs every page its user opens, and any of them may open a WebSocket to 127.0.0.1:
listening on localhost keeps other machines out, not other pages. So, as notebook servers do,
:class:`StationAccess` checks every request before it is served (see SECURITY.md):

- **Host**: the name and port the request was sent to must be ones the station serves
  (127.0.0.1, localhost, ::1, the ``--host`` name, the hosts of ``--allow-origin``). A
  DNS-rebinding page reaches the station under its own name (``evil.example:8080``): refused.
- **Origin** (WebSocket handshakes): the page that opens the socket must be the station's own
  (``scheme://host:port`` of an address it serves) or one given with ``--allow-origin`` (a
  reverse proxy in front of it). A browser always sends it; any other page's is refused.
- **Token**: a secret made at each start (or read with ``--token-file``), required in the
  socket's address (``/ws?token=...``). The page takes it from its own address, as the URL the
  station prints at start gives it (``http://127.0.0.1:8080/?token=...``).

Every refusal is an HTTP 403 before the upgrade, with the reason as its body.
"""

from __future__ import annotations

import hmac
import ipaddress
import re
import secrets
import socket
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

LOCAL_NAMES = ("127.0.0.1", "localhost", "::1")
WILDCARDS = ("0.0.0.0", "::", "")
TOKEN_PATTERN = re.compile(r"[A-Za-z0-9_\-]{16,256}")
DEFAULT_PORTS = {"http": 80, "https": 443}


class AccessError(ValueError):
    """The station's access cannot be set up as asked (a bad token file, origin or host); the text
    names the setting and what to do."""


def new_token() -> str:
    """A fresh secret: 32 random bytes, URL-safe (43 characters)."""
    return secrets.token_urlsafe(32)


def read_token(path: Path) -> tuple[str, str | None]:
    """The token in ``path`` and a warning if others may read the file (None if not)."""
    try:
        text = path.read_text().strip()
        mode = path.stat().st_mode
    except OSError as exc:
        raise AccessError(f"--token-file {path}: cannot read it ({exc.strerror}); create one with: python -c "
                          f"\"import secrets; print(secrets.token_urlsafe(32))\" > {path}") from exc
    if not TOKEN_PATTERN.fullmatch(text):
        raise AccessError(f"--token-file {path}: the token must be 16-256 characters of A-Z a-z 0-9 _ - "
                          f"(it goes into a URL), got {len(text)} characters")
    warning = None
    if mode & (stat.S_IRGRP | stat.S_IROTH):
        warning = f"--token-file {path} is readable by other users (chmod 600 {path})"
    return text, warning


def _authority(scheme: str, host: str, port: int | None) -> tuple[str, str, int]:
    """(scheme, host, port) as compared: lowercase, brackets of IPv6 removed, default port filled in."""
    host = host.strip("[]").lower()
    return scheme.lower(), host, port if port is not None else DEFAULT_PORTS.get(scheme.lower(), 0)


def _origin(text: str) -> tuple[str, str, int] | None:
    """An Origin (``scheme://host[:port]``) as compared, or None if it is not one."""
    try:
        parts = urlsplit(text.strip())
        port = parts.port
    except ValueError:
        return None
    if parts.scheme.lower() not in DEFAULT_PORTS or not parts.hostname or parts.path not in ("", "/") \
            or parts.query or parts.username is not None:
        return None
    return _authority(parts.scheme, parts.hostname, port)


def _host_header(text: str) -> tuple[str, int | None] | None:
    """A Host header (``host[:port]``, IPv6 in brackets) as (host, port or None), or None if malformed."""
    match = re.fullmatch(r"(\[[0-9a-f:.]+\]|[a-z0-9.\-_]+)(?::(\d{1,5}))?", text.strip().lower())
    if match is None:
        return None
    return match.group(1).strip("[]"), int(match.group(2)) if match.group(2) else None


def served_names(host: str) -> tuple[str, ...]:
    """The names a station bound to ``host`` answers to: the local ones, ``host`` itself and, for a
    wildcard address, this machine's name and addresses."""
    names = list(LOCAL_NAMES)
    if host in WILDCARDS:
        hostname = socket.gethostname()
        names += [hostname, socket.getfqdn()]
        try:
            names += [str(info[4][0]) for info in socket.getaddrinfo(hostname, None)]
        except OSError:
            pass
    else:
        names.append(host)
    return tuple(dict.fromkeys(name.strip("[]").lower() for name in names if name))


@dataclass(frozen=True)
class StationAccess:
    """The station's checks: the hosts and origins it accepts and its token."""

    token: str
    port: int
    host: str = "127.0.0.1"
    tls: bool = False
    allow_origins: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not TOKEN_PATTERN.fullmatch(self.token):
            raise AccessError("the station's token must be 16-256 characters of A-Z a-z 0-9 _ -")
        for origin in self.allow_origins:
            if _origin(origin) is None:
                raise AccessError(f"--allow-origin {origin!r} is not an origin: give scheme://host[:port], "
                                  "e.g. https://station.example.org")

    @property
    def scheme(self) -> str:
        return "https" if self.tls else "http"

    @property
    def origins(self) -> frozenset[tuple[str, str, int]]:
        """(scheme, host, port) of the pages that may open the socket, and of the addresses a
        request may be sent to: the station's own under every name it serves, and the allowed
        origins (a reverse proxy passes its own Host on)."""
        own = {(self.scheme, name, self.port) for name in served_names(self.host)}
        return frozenset(own | {o for o in map(_origin, self.allow_origins) if o is not None})

    def url(self) -> str:
        """The address to open, with the token (printed at start)."""
        shown = "127.0.0.1" if self.host in WILDCARDS else self.host
        try:
            if ipaddress.ip_address(shown).version == 6:
                shown = f"[{shown}]"
        except ValueError:
            pass
        return f"{self.scheme}://{shown}:{self.port}/?token={self.token}"

    def _serves(self, host: str, port: int | None) -> bool:
        """Whether a request sent to ``host:port`` reached an address of this station (a Host
        without a port names the default port of the scheme it was sent with)."""
        return any(host == name and (port == own or (port is None and own == DEFAULT_PORTS[scheme]))
                   for scheme, name, own in self.origins)

    def refuse_host(self, host: str | None) -> str | None:
        """Why a request sent to ``host`` (its Host header) is refused, or None."""
        if not host:
            return "no Host header"
        parsed = _host_header(host)
        if parsed is None or not self._serves(*parsed):
            return (f"Host {host[:80]!r} is not an address this station serves; open it at "
                    f"{self.scheme}://127.0.0.1:{self.port}/ (or add a reverse proxy's origin with --allow-origin)")
        return None

    def refuse_socket(self, path: str, headers: Mapping[str, str]) -> str | None:
        """Why a WebSocket handshake (request ``path`` with its query, ``headers``) is refused, or None."""
        reason = self.refuse_host(headers.get("Host"))
        if reason is not None:
            return reason
        origin = headers.get("Origin")
        if origin is None:
            return ("no Origin header: the socket is for the station's own page (a script must send "
                    f"Origin: {self.scheme}://127.0.0.1:{self.port})")
        if _origin(origin) not in self.origins:
            return (f"Origin {origin[:80]!r} is not the station's own page; only pages served by this station "
                    "(or an origin given with --allow-origin) may open its socket")
        tokens = parse_qs(urlsplit(path).query).get("token", [])
        if not tokens:
            return "no token: open the address the station printed at start (.../?token=...)"
        if len(tokens) != 1 or not hmac.compare_digest(tokens[0].encode(), self.token.encode()):
            return "wrong token: the station makes a new one at every start (unless --token-file); use the one it printed"
        return None


def station_access(port: int, host: str = "127.0.0.1", *, token_file: Path | None = None, tls: bool = False,
                   allow_origins: Sequence[str] = ()) -> tuple[StationAccess, list[str]]:
    """The station's access from its command line, and warnings to log (a token file others can read,
    an address beyond this machine without TLS)."""
    warnings: list[str] = []
    if token_file is None:
        token = new_token()
    else:
        token, warning = read_token(token_file)
        if warning:
            warnings.append(warning)
    if host not in LOCAL_NAMES and not tls:
        warnings.append(f"listening on {host or '*'} without TLS: the token and everything the station shows cross the "
                        "network in clear (give --certfile/--keyfile, or put a TLS proxy in front)")
    return StationAccess(token, port, host, tls, tuple(allow_origins)), warnings
