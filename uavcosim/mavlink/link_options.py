"""The MAVLink link's command-line flags, checked and opened the same way for ``uavcosim run --mavlink URL`` and
``uavcosim mavlink replay RUN_DIR --to URL``.

:func:`add_link_flags` declares them; :func:`open_link` checks them all before anything is opened (one line, exit
2, no file touched), opens the tlog and the link, waits for the autopilot's heartbeat and sets its mode when asked,
and on any refusal closes what it opened and removes a tlog it created.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uavcosim.errors import InputError, UsageError

__all__ = ["add_link_flags", "link_flags_given", "open_link", "OpenLink", "gcs_ids"]

FORMATS = ("attitude", "actuators", "rc-override")
MODES = ("MANUAL", "GUIDED", "OFFBOARD")


def gcs_ids(text: str) -> tuple[int, int]:
    """``SYS/COMP`` -> (system id, component id), each 1-255 (an argparse type).

    Args:
        text: the flag's value.

    Returns:
        (system, component).

    Raises:
        argparse.ArgumentTypeError: not two ids of 1-255.
    """
    a, sep, b = text.partition("/")
    try:
        ids = (int(a), int(b))
    except ValueError:
        ids = (0, 0)
    if not sep or not all(1 <= i <= 255 for i in ids):
        raise argparse.ArgumentTypeError(f"{text!r}: expected SYS/COMP, each 1-255 (such as 255/190)")
    return ids


def add_link_flags(p: argparse.ArgumentParser, *, what: str) -> None:
    """Declare the link's flags (all but the URL) on ``p``.

    Args:
        p: the subcommand's parser.
        what: the URL flag's name, for the help texts (``--mavlink``, ``--to``).
    """
    p.add_argument("--mavlink-allow-remote", action="store_true",
                   help=f"admit a {what} host that is not a loopback address")
    p.add_argument("--mavlink-signing-key", type=Path, metavar="FILE",
                   help="sign MAVLink 2 frames with the key in FILE (32 bytes, or a passphrase hashed with SHA-256 "
                        "as MAVProxy does); unsigned or wrongly signed frames received are rejected and counted")
    p.add_argument("--mavlink-wait-s", type=float, metavar="S",
                   help="wait up to S s for the autopilot's HEARTBEAT before flying, and target its ids")
    p.add_argument("--mavlink-mode", choices=MODES,
                   help="with --mavlink-wait-s: set the autopilot's mode (COMMAND_LONG DO_SET_MODE, its COMMAND_ACK "
                        "checked) before flying: MANUAL for rc-override, GUIDED (ArduPlane) or OFFBOARD (PX4) for "
                        "attitude")
    p.add_argument("--mavlink-link-timeout-s", type=float, default=3.0, metavar="S",
                   help="the link is lost once the autopilot's heartbeat is not heard for S s (default 3)")
    p.add_argument("--tlog", type=Path, metavar="FILE",
                   help=f"with {what}: record every frame sent and received as a tlog here (default for a run: "
                        f"OUT/mavlink.tlog)")
    p.add_argument("--force", action="store_true", help="let --tlog overwrite an existing file")
    p.add_argument("--mavlink-format", choices=FORMATS, default="attitude",
                   help="SET_ATTITUDE_TARGET, SET_ACTUATOR_CONTROL_TARGET or RC_CHANNELS_OVERRIDE; with --plant "
                        "mavlink, attitude makes the autopilot fly the roll reference, the others take the PBC's "
                        "surfaces")
    p.add_argument("--mavlink-gcs-ids", type=gcs_ids, default=(255, 190), metavar="SYS/COMP",
                   help="our system and component ids (default 255/190; ArduPilot takes overrides from SYSID_MYGCS)")
    p.add_argument("--mavlink-rate-hz", type=float, metavar="HZ",
                   help="command messages per simulated second (default: every control tick, 50 Hz)")
    p.add_argument("--mavlink-rc", metavar="MAP",
                   help="rc-override channels: FUNC=CH[:LOW:TRIM:HIGH],... with FUNC roll, pitch, throttle, yaw "
                        "(default roll=1, pitch=2, throttle=3, yaw=4, 1100:1500:1900 us; LOW > HIGH reverses)")


def link_flags_given(args: argparse.Namespace) -> list[str]:
    """The link flags given (those that mean nothing without a URL).

    Args:
        args: the parsed flags.

    Returns:
        Their names, in declaration order.
    """
    return [f for f, v in (("--tlog", args.tlog), ("--mavlink-signing-key", args.mavlink_signing_key),
                           ("--mavlink-wait-s", args.mavlink_wait_s), ("--mavlink-mode", args.mavlink_mode),
                           ("--mavlink-allow-remote", args.mavlink_allow_remote or None),
                           ("--mavlink-rate-hz", args.mavlink_rate_hz), ("--mavlink-rc", args.mavlink_rc))
            if v is not None]


def _open_tlog(path: Path | None, force: bool, temporary: bool) -> tuple[Any, Path | None]:
    """``--tlog FILE`` (refused if it exists, unless ``force``), or with ``temporary`` a temporary file (a run's
    ``mavlink.tlog``), or nothing. Returns ``(file or None, temporary path or None)``."""
    if path is None:
        if not temporary:
            return None, None
        fd, name = tempfile.mkstemp(prefix="uavcosim-tlog-", suffix=".tlog")
        return os.fdopen(fd, "wb"), Path(name)
    if path.is_dir():
        raise UsageError(f"--tlog {path}: is a directory")
    if not path.parent.is_dir():
        raise UsageError(f"--tlog {path}: no such directory {path.parent}")
    if path.exists() and not force:
        raise UsageError(f"--tlog {path}: exists; give --force to overwrite it")
    try:
        return path.open("wb" if force else "xb"), None
    except OSError as e:
        raise UsageError(f"--tlog {path}: cannot write ({e.strerror or e})") from None


@dataclass
class OpenLink:
    """An open link: the shim, the tlog file it records into (or None), and the temporary tlog that becomes a
    run's ``mavlink.tlog`` (None with ``--tlog`` or for a replay)."""

    shim: Any
    tlog: Any
    tlog_tmp: Path | None

    def close(self) -> None:
        """Close the link and the tlog file (flushed: it is complete once this returns); again does nothing."""
        self.shim.close()
        if self.tlog is not None:
            self.tlog.close()


@contextlib.contextmanager
def open_link(args: argparse.Namespace, url: str, *, flag: str, control_rate_hz: float, first: Any,
              temporary_tlog: bool) -> Iterator[OpenLink]:
    """Check the link flags, open the tlog and the link, wait for the heartbeat and set the mode when asked.

    Args:
        args: the parsed flags (:func:`add_link_flags`).
        url: the link's URL.
        flag: the URL flag's name, for messages.
        control_rate_hz: the command rate's upper bound (the control rate).
        first: the :class:`~uavcosim.mavlink.shim.Setpoint` streamed before a PX4 OFFBOARD mode change.
        temporary_tlog: without ``--tlog``, record into a temporary file (a run's ``mavlink.tlog``).

    Yields:
        :class:`OpenLink`; the link and the tlog file are closed on leaving, or before by :meth:`OpenLink.close`
        (the temporary tlog is the caller's to move or delete).

    Raises:
        UsageError: a refused URL or flag value, a tlog that cannot be written, a link pymavlink cannot open.
        SetupError: no heartbeat within ``--mavlink-wait-s``, a mode refused or not acknowledged.
    """
    from uavcosim.mavlink.shim import MavlinkShim, RcMap, signing_key_from_file
    from uavcosim.mavlink.transport import check_link

    for name, v in (("--mavlink-wait-s", args.mavlink_wait_s), ("--mavlink-link-timeout-s",
                                                                args.mavlink_link_timeout_s)):
        if v is not None and not (0.0 < v <= 3600.0):
            raise UsageError(f"{name} {v:g}: must be in (0, 3600] s")
    if args.mavlink_mode is not None and args.mavlink_wait_s is None:
        raise UsageError("--mavlink-mode needs the autopilot's heartbeat: give --mavlink-wait-s too")
    if args.mavlink_rate_hz is not None and not (0.0 < args.mavlink_rate_hz <= control_rate_hz):
        raise UsageError(f"--mavlink-rate-hz {args.mavlink_rate_hz:g}: must be in (0, {control_rate_hz:g}] "
                         f"(the control rate)")
    rc_map = None
    if args.mavlink_rc is not None:
        if args.mavlink_format != "rc-override":
            raise UsageError("--mavlink-rc maps RC channels: give it with --mavlink-format rc-override")
        rc_map = RcMap.parse(args.mavlink_rc)
    key = signing_key_from_file(args.mavlink_signing_key) if args.mavlink_signing_key is not None else None
    if args.force and args.tlog is None:
        raise UsageError("--force allows --tlog to overwrite its file: give it with --tlog")
    try:
        check_link(url, allow_remote=args.mavlink_allow_remote)   # before the tlog is created
    except UsageError as e:
        raise UsageError(str(e).replace("--mavlink", flag, 1)) from None
    existed = args.tlog is not None and args.tlog.exists()
    tlog, tlog_tmp = _open_tlog(args.tlog, args.force, temporary_tlog)
    shim = None
    try:
        try:
            shim = MavlinkShim(url, args.mavlink_format, allow_remote=args.mavlink_allow_remote, tlog=tlog,
                               signing_key=key, link_timeout_s=args.mavlink_link_timeout_s,
                               source_system=args.mavlink_gcs_ids[0], source_component=args.mavlink_gcs_ids[1],
                               rc_map=rc_map, rate_hz=args.mavlink_rate_hz)
        except ValueError as e:   # the link cannot be opened: bad input, nothing left behind
            raise e if isinstance(e, UsageError) else UsageError(f"{flag}: {e}") from None
        if args.mavlink_wait_s is not None:
            shim.wait_heartbeat(args.mavlink_wait_s)
            if args.mavlink_mode is not None:
                shim.set_mode(args.mavlink_mode, first)
    except InputError:
        if shim is not None:
            shim.close()
        if tlog is not None:
            tlog.close()
        if args.tlog is not None and not existed:
            args.tlog.unlink(missing_ok=True)
        if tlog_tmp is not None:
            tlog_tmp.unlink(missing_ok=True)
        raise
    link = OpenLink(shim, tlog, tlog_tmp)
    try:
        yield link
    finally:
        link.close()
