"""Output directories that never lie: a run's files appear as one complete set, or not at all.

:func:`output_dir` writes into a temporary sibling of the output directory and then swaps it into place. The files
a previous run wrote there (listed in its manifest, :data:`MANIFEST`) are replaced as a set; every other file the
user keeps in the directory survives (hard-linked into the new set before the swap). On Linux the swap is one
``renameat2(RENAME_EXCHANGE)``: at every instant the directory holds either the previous complete set or the new
one. Elsewhere it is two renames, with the previous set kept aside until the new one is in place. An exception (an
interrupt, a full disk) while the set is written leaves the previous set untouched and removes the temporary one.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from uavcosim import stop
from uavcosim.errors import UsageError

__all__ = ["MANIFEST", "output_dir", "check_output_dir", "check_target_dir", "check_output_file", "draw_figures", "own"]

MANIFEST = ".uavcosim-outputs.json"
"""The file, in an output directory, that lists the files the last run wrote there (and so owns)."""
_TMP_PREFIX = ".uavcosim-tmp-"
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _resolved(out: str | Path, flag: str) -> Path:
    """``out`` absolute and normalised, symbolic links resolved; a link that does not resolve (a loop, a target in a
    directory that refuses lookups) is refused."""
    if not str(out).strip():
        raise UsageError(f"{flag}: a path is required (got an empty one)")
    try:
        p = Path(os.path.realpath(Path(out).expanduser(), strict=False))
    except (OSError, RuntimeError) as e:
        raise UsageError(f"{flag} {out}: cannot be resolved ({e})") from None
    if p.is_symlink():
        raise UsageError(f"{flag} {out}: is a symbolic link that does not resolve (a loop?)")
    return p


def _nearest_existing(p: Path, out: str | Path, flag: str) -> Path:
    """The nearest existing ancestor of ``p`` (``p`` itself when it exists), which must be a directory."""
    anc = p
    while not anc.exists():
        if anc.is_symlink():
            raise UsageError(f"{flag} {out}: {anc} is a symbolic link that does not resolve")
        anc = anc.parent
    if not anc.is_dir():
        raise UsageError(f"{flag} {out}: {anc} is a file, not a directory")
    return anc


def _probe(d: Path, out: str | Path, flag: str, what: str = "") -> None:
    """Write and remove a file in directory ``d``: permission bits do not bind the superuser and some file systems
    (``/proc``) refuse files whatever they say, so only a write tells."""
    try:
        fd, name = tempfile.mkstemp(prefix=".uavcosim-probe-", dir=d)
        os.close(fd)
        os.unlink(name)
    except OSError as e:
        raise UsageError(f"{flag} {out}: {d} is not writable{what} ({e.strerror or e})") from None


def check_output_dir(out: str | Path) -> Path:
    """Check, before anything is flown, that ``out`` can receive a run's outputs.

    Args:
        out: the output directory (created if missing, with its parents, when the outputs are written). A
            symbolic link is followed: the outputs go to its target.

    Returns:
        ``out`` as an absolute, normalised path (symbolic links resolved).

    Raises:
        UsageError: ``out`` is empty, is (or is under) a file, is ``/``, a mount point, the working directory or
            one of its ancestors (a run replaces its directory as a whole), a symbolic link that does not resolve,
            or a file cannot be written in its nearest existing ancestor (and in its parent when it exists).
    """
    p = _resolved(out, "--out")
    if p.exists() and not p.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    if p == p.parent or (p.exists() and os.path.ismount(p)):
        raise UsageError(f"--out {out}: is a file system root or mount point; give a directory inside it")
    try:
        cwd = Path(os.path.realpath(os.getcwd()))
    except OSError:
        cwd = None
    if cwd is not None and (p == cwd or p in cwd.parents):
        raise UsageError(f"--out {out}: is the working directory or one of its ancestors; give a subdirectory")
    anc = _nearest_existing(p if p.exists() else p.parent, out, "--out")
    _probe(anc, out, "--out")
    if p.exists():
        _probe(p.parent, out, "--out", " (the outputs are swapped in there)")
    return p


def check_target_dir(out: str | Path, flag: str = "--out") -> Path:
    """Check that files can be written into directory ``out`` (created if missing), keeping what it holds.

    Args:
        out: the directory.
        flag: the option that gave it, for the message.

    Returns:
        ``out`` absolute and normalised (symbolic links resolved).

    Raises:
        UsageError: ``out`` is empty, a file or under one, a symbolic link that does not resolve, or a file cannot be
            written in it or in its nearest existing ancestor.
    """
    p = _resolved(out, flag)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {out}: exists and is not a directory")
    _probe(_nearest_existing(p, out, flag), out, flag)
    return p


def check_output_file(path: str | Path, flag: str = "--out") -> Path:
    """Check, before the work that produces it, that file ``path`` can be written (its directories created).

    Args:
        path: the file.
        flag: the option that gave it, for the message.

    Returns:
        ``path`` absolute and normalised (symbolic links resolved).

    Raises:
        UsageError: ``path`` is empty, an existing directory, under a file, a symbolic link that does not resolve,
            or a file cannot be written in its nearest existing directory.
    """
    p = _resolved(path, flag)
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a directory; give a file name")
    _probe(_nearest_existing(p.parent, path, flag), path, flag)
    return p


def _owned(out: Path) -> set[str]:
    """The names the previous run wrote in ``out`` (from its manifest)."""
    try:
        names = json.loads((out / MANIFEST).read_text(encoding="utf-8")).get("files", [])
        return {str(n) for n in names if isinstance(n, str) and "/" not in n} | {MANIFEST}
    except (OSError, ValueError, AttributeError):
        return {MANIFEST}


def own(out: str | Path, name: str) -> None:
    """Add ``name`` (a file written into the output directory ``out`` after its run, such as an export) to the
    manifest, so that the next run replaces it with its set instead of keeping it as the user's.

    Args:
        out: the output directory.
        name: the file's name in it.
    """
    m = Path(out) / MANIFEST
    if not m.is_file():
        return
    try:
        doc = json.loads(m.read_text(encoding="utf-8"))
        files = [f for f in doc.get("files", []) if isinstance(f, str)]
    except (OSError, ValueError, AttributeError):
        return
    if name not in files:
        tmp = m.with_name(m.name + ".tmp")
        tmp.write_text(json.dumps({"files": sorted([*files, name])}, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, m)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2``); False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


def _link_or_copy(src: Path, dst: Path) -> None:
    if src.is_dir() and not src.is_symlink():
        shutil.copytree(src, dst, symlinks=True, copy_function=_link_file)
    elif src.is_symlink():
        os.symlink(os.readlink(src), dst)
    else:
        _link_file(src, dst)


def _link_file(src: str | Path, dst: str | Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def _leftovers(out: Path) -> None:
    """Clean up after runs into ``out`` that were killed: their temporary sets are removed; a previous set a killed
    run had moved aside (the two-rename swap, where ``renameat2`` is missing) is put back when ``out`` is gone.
    Only directories of dead processes are touched, never a live run's."""
    for kind in ("tmp", "old"):
        prefix = f"{_TMP_PREFIX}{kind}~"
        for d in out.parent.iterdir():
            name = d.name
            if not name.startswith(prefix):
                continue
            pid_s, sep, rest = name[len(prefix):].partition("~")
            if not sep or not pid_s.isdigit() or not rest.startswith(out.name + "~") or _alive(int(pid_s)):
                continue
            if kind == "old" and not out.exists():
                os.rename(d, out)
            else:
                shutil.rmtree(d, ignore_errors=True)


def _mkdir_beside(out: Path, kind: str) -> Path:
    return Path(tempfile.mkdtemp(prefix=f"{_TMP_PREFIX}{kind}~{os.getpid()}~{out.name}~", dir=out.parent))


@contextlib.contextmanager
def output_dir(out: str | Path) -> Iterator[Path]:
    """Write a run's outputs as one set: yields a temporary directory to write into, then swaps it into ``out``.

    Args:
        out: the output directory.

    Yields:
        The temporary directory (a sibling of ``out``); every file written there is part of the new set.

    Raises:
        UsageError: ``out`` cannot receive outputs (:func:`check_output_dir`).
        OSError: the set could not be written or swapped in (the previous set is then as it was).
    """
    out = check_output_dir(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _leftovers(out)
    tmp: Path | None = _mkdir_beside(out, "tmp")
    moved: list[str] = []   # user files that could not be linked or copied: moved into the new set instead
    swapped = False
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, (out.stat().st_mode & 0o7777) if out.exists() else 0o777 & ~umask)
        yield tmp
        stop.check()   # an interrupt swallowed while writing: the previous set stays
        new = sorted(p.name for p in tmp.iterdir())
        (tmp / MANIFEST).write_text(json.dumps({"files": new}, indent=1) + "\n", encoding="utf-8")
        if out.exists():
            owned = _owned(out)
            for p in out.iterdir():   # the user's own files stay
                if p.name not in owned and not (tmp / p.name).exists():
                    try:
                        _link_or_copy(p, tmp / p.name)
                    except OSError:   # unreadable by us (someone else's file): moved, and moved back on failure
                        shutil.rmtree(tmp / p.name, ignore_errors=True)
                        os.rename(p, tmp / p.name)
                        moved.append(p.name)
            if _exchange(tmp, out):
                swapped = True
            else:
                aside = _mkdir_beside(out, "old")
                aside.rmdir()
                os.rename(out, aside)
                try:
                    os.rename(tmp, out)
                except BaseException:
                    os.rename(aside, out)   # the previous set back in place
                    raise
                swapped = True
                tmp = aside
        else:
            os.rename(tmp, out)
            swapped, tmp = True, None
    finally:
        if not swapped and tmp is not None:
            for name in moved:   # the user's files go back where they were
                with contextlib.suppress(OSError):
                    os.rename(tmp / name, out / name)
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def draw_figures(tmp: Path, draw: Callable[[], Sequence[str | Path]]) -> list[str]:
    """Draw a run's figures into the set being written; a figure that fails must not lose the run.

    Args:
        tmp: the directory of the set being written (:func:`output_dir`).
        draw: draws the figures into ``tmp`` and returns their paths.

    Returns:
        The names of the figures written; none when drawing failed: then the figures already drawn are removed
        (no half set) and one warning line is printed on stderr.
    """
    before = set(tmp.iterdir())
    try:
        return [Path(f).name for f in draw()]
    except Exception as e:   # noqa: BLE001 -- any failure in plotting
        for f in set(tmp.iterdir()) - before:
            f.unlink(missing_ok=True)
        print(f"uavcosim: warning: figures skipped ({type(e).__name__}: {' '.join(str(e).split())})",
              file=sys.stderr)
        return []
