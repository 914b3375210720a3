"""Which MAVLink links a run may open: network URLs and serial devices only, loopback unless asked otherwise.

pymavlink's ``mavlink_connection`` reads any other string as a file to log into (``--mavlink victim.toml`` used to
truncate the scenario file into 48 KB of binary), runs an existing path containing ``/bin/`` as a program, and
treats a new ``.tlog`` path as a serial port. :func:`check_link` admits only:

- ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``udp:HOST:PORT`` (pymavlink's ``udp`` listens), ``tcp:HOST:PORT`` and
  ``tcpin:HOST:PORT``, with a port in 1..65535 and a host that is a loopback address (``127.0.0.0/8``, ``::1``,
  ``localhost``) unless ``allow_remote``; a listening URL on the wildcard address (``0.0.0.0``, ``::``) is remote;
- a serial device: an existing character device under ``/dev/`` (``/dev/ttyACM0``, optionally ``,BAUD``), or a
  Windows ``COM<n>`` port.

Everything else is refused with one line naming the accepted forms (the CLI's exit 2), before any socket or file is
opened.
"""

from __future__ import annotations

import ipaddress
import os
import re
import socket
import stat
from dataclasses import dataclass

from uavcosim.errors import UsageError

__all__ = ["Link", "check_link", "NETWORK_SCHEMES"]

NETWORK_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")
"""The URL schemes a link may use (pymavlink's names)."""

_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, a serial device "
          "(/dev/..., COM<n>)")


@dataclass(frozen=True)
class Link:
    """An admitted link: ``url`` as pymavlink opens it, its ``kind`` (a scheme, or ``serial``), host and port."""

    url: str
    kind: str
    host: str | None = None
    port: int | None = None
    baud: int | None = None


def _is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:   # a name: every address it resolves to must be loopback
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def check_link(url: str, *, allow_remote: bool = False) -> Link:
    """Admit a MAVLink URL or serial device, or refuse it.

    Args:
        url: what the user gave (``--mavlink``).
        allow_remote: admit non-loopback hosts (``--mavlink-allow-remote``).

    Returns:
        The :class:`Link`.

    Raises:
        UsageError: not one of the accepted forms (a file path, another scheme, a bad port, a missing or
            non-device ``/dev`` path), or a non-loopback host without ``allow_remote``.
    """
    if not isinstance(url, str) or not url or len(url) > 512 or not url.isprintable():
        raise UsageError(f"--mavlink: expected one of {_FORMS}")
    m = re.fullmatch(r"COM([1-9][0-9]{0,2})(?:,([0-9]{3,7}))?", url)
    if m:
        return Link(url, "serial", baud=int(m.group(2)) if m.group(2) else None)
    if url.startswith("/dev/"):
        dev, _, baud = url.partition(",")
        if baud and not baud.isdigit():
            raise UsageError(f"--mavlink {url!r}: the baud rate after ',' must be a number")
        real = os.path.realpath(dev)
        try:
            st = os.stat(real)
        except OSError:
            raise UsageError(f"--mavlink {url!r}: no such serial device") from None
        if not real.startswith("/dev/") or not stat.S_ISCHR(st.st_mode):
            raise UsageError(f"--mavlink {url!r}: not a serial (character) device")
        return Link(url, "serial", baud=int(baud) if baud else None)
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in NETWORK_SCHEMES:
        raise UsageError(f"--mavlink {url!r}: expected one of {_FORMS} (file paths and other schemes are refused; "
                         f"a tlog is written with --tlog)")
    if rest.startswith("["):   # [v6]:port
        host, close, port_s = rest[1:].partition("]")
        port_s = port_s[1:] if port_s.startswith(":") else "x"
        if not close:
            raise UsageError(f"--mavlink {url!r}: expected {scheme}:[IPv6]:PORT")
    else:
        host, _, port_s = rest.rpartition(":")
    if not host or not port_s.isdigit() or not 1 <= int(port_s) <= 65535:
        raise UsageError(f"--mavlink {url!r}: expected {scheme}:HOST:PORT with a port in 1..65535")
    port = int(port_s)
    wildcard = host in ("0.0.0.0", "::", "")
    if not allow_remote and (wildcard or not _is_loopback(host)):
        why = "listens on every interface" if wildcard else "is not a loopback address"
        raise UsageError(f"--mavlink {url!r}: {host} {why}; links are loopback-only unless "
                         f"--mavlink-allow-remote is given")
    return Link(url, scheme, host=host, port=port)
