"""Writing artifacts safely: atomic, never through a symlink, one run per output folder.

Every file mmac writes (results, figures, claims, replay pages) goes through
:func:`write_atomic`: the content is written into a fresh temporary file next to its
target, flushed to disk, and renamed over the target (``os.replace``, atomic on POSIX
and Windows). An interrupted or failed write therefore leaves either the old file or
the new one, never a truncated one; the temporary file is removed (also on SIGTERM:
:func:`remove_pending` is called by the signal handlers of the ``mmac`` command and of
its worker processes). A full disk or any other OS error is an
:class:`~mmac.errors.MmacError` naming the file.

A target that exists but is not a regular file (a symlink, even a broken one, a
device such as ``/dev/null``, a FIFO, a folder) is refused, with or without
``force``: :func:`check_target` before the work starts, and again just before the
rename. The rename itself replaces a directory entry and never follows a link.

:class:`OutputLock` makes one output folder belong to one run at a time: a second run
on the same folder is refused with the holder's pid, host and start time; the lock of
a process that died is taken over (it is an ``flock``, which the kernel releases when
its holder exits).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import secrets
import socket
import stat
import time
from pathlib import Path

from .errors import MmacError

__all__ = ["OutputLock", "check_target", "prepare_output_dir", "record_writes", "remove_pending", "write_atomic", "write_text_atomic"]

#: Temporary files of writes in progress in this process (removed by :func:`remove_pending`).
_PENDING: set[str] = set()
#: The lists that :func:`record_writes` blocks collect completed targets into.
_JOURNALS: list[list] = []


def _kind(mode: int) -> str:
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_target(path) -> None:
    """Raise :class:`~mmac.errors.MmacError` if ``path`` exists and is not a regular file.

    ``lstat`` is used, so a symlink is refused as such (a broken one too), never followed:
    an artifact must not be written into whatever a planted link points to.
    """
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):  # (a folder that is a file: reported where it is made)
        return
    except ValueError as exc:  # a NUL byte in the path
        raise MmacError(f"{path!r}: not a usable file path ({exc})") from None
    except OSError as exc:
        raise MmacError(f"{path}: cannot check the output file ({exc.strerror or exc})") from exc
    if not stat.S_ISREG(st.st_mode):
        raise MmacError(f"{path} is {_kind(st.st_mode)}, not a regular file: refusing to write over it "
                        "(remove it, or choose another output path)")


def _error(target, exc: OSError, what: str) -> MmacError:
    reason = "no space left on the device" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
    return MmacError(f"{target}: cannot write the {what} ({reason})")


def write_atomic(files: dict, *, what: str = "file") -> list[Path]:
    """Write ``{target: write}`` atomically, where ``write(f)`` fills a binary file.

    Each target gets a temporary file ``.<name>.<pid>.<hex>.tmp`` in its own folder (so
    the rename stays on one file system), created exclusively (``O_EXCL``: it cannot be a
    planted link) with the usual umask permissions. Once every one is written and
    flushed they are renamed over their targets, each checked again with
    :func:`check_target` just before. On any failure no temporary file is left and no
    target is touched by the failed write; an ``OSError`` (a full disk, a read-only
    folder) becomes an :class:`~mmac.errors.MmacError` naming the file and ``what`` it is.

    Returns the targets, as paths.
    """
    done: dict[Path, str] = {}
    target = None
    try:
        for target, write in files.items():
            target = Path(target)
            check_target(target)
            tmp = str(target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"))
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
            _PENDING.add(tmp)
            try:
                fd = os.open(tmp, flags, 0o666)
            except BaseException:
                _PENDING.discard(tmp)
                raise
            done[target] = tmp
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
        for target, tmp in done.items():
            check_target(target)
            os.replace(tmp, target)
            _PENDING.discard(tmp)
            for journal in _JOURNALS:
                journal.append(target)
    except BaseException as exc:
        for tmp in done.values():
            _unlink(tmp)
        if isinstance(exc, OSError):
            raise _error(target, exc, what) from exc
        raise
    return list(done)


def write_text_atomic(path, text: str, *, what: str = "file") -> Path:
    """:func:`write_atomic` of one UTF-8 text file; returns its path."""
    data = text.encode("utf-8")
    return write_atomic({Path(path): lambda f: f.write(data)}, what=what)[0]


def _unlink(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except OSError:
        pass
    _PENDING.discard(tmp)


@contextlib.contextmanager
def record_writes():
    """``with record_writes() as written:`` collects into the list ``written`` every file
    :func:`write_atomic` completes inside the block (e.g. to say what an interrupted
    command kept)."""
    journal: list[Path] = []
    _JOURNALS.append(journal)
    try:
        yield journal
    finally:
        _JOURNALS.remove(journal)


def remove_pending() -> None:
    """Remove the temporary files of the writes still in progress in this process (for a
    signal handler that ends the process without unwinding)."""
    for tmp in list(_PENDING):
        _unlink(tmp)


# ============================================================================ folders
def prepare_output_dir(path, *, subdirs=()) -> Path:
    """Create the output folder ``path`` and check that it can be written, before any work
    starts; an :class:`~mmac.errors.MmacError` naming the path otherwise (``path`` is a
    file, lies under a file, or is read-only). Each of ``subdirs`` (folders inside it the
    job will write into) is checked the same way if it exists, and is not created."""
    path = Path(path)
    if "\0" in str(path):
        raise MmacError(f"{str(path)!r}: not a usable folder path (it holds a NUL byte)")
    for d in (path, *(path / s for s in subdirs)):
        for p in (d, *d.parents):
            if p.exists() and not p.is_dir():
                what = "" if p == d else f" (it lies under {p}, which is a file)"
                raise MmacError(f"{d}: cannot be the output folder{what or ', it is a file'}")
        if d != path and not d.exists():
            continue
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MmacError(f"{d}: cannot create the output folder ({exc.strerror or exc})") from exc
        probe = d / f".mmac-probe.{os.getpid()}.{secrets.token_hex(4)}"
        try:
            os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            os.unlink(probe)
        except OSError as exc:
            raise MmacError(f"{d}: the output folder is not writable ({exc.strerror or exc})") from exc
    return path


class OutputLock:
    """An exclusive lock on an output folder, for the length of a ``with`` block.

    The lock is ``<folder>/.mmac.lock``, held with ``flock`` and holding the holder's
    pid, host, start time and command (JSON). A second lock on the same folder raises
    :class:`~mmac.errors.MmacError` saying who holds it. The kernel releases an
    ``flock`` when its process dies, so the lock file a crashed run leaves behind is
    simply taken over. On a platform without ``fcntl`` (Windows) the folder is not locked.
    """

    NAME = ".mmac.lock"

    def __init__(self, folder, *, command: str = "mmac"):
        self.path = Path(folder) / self.NAME
        self.command = command
        self._fd = None

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            return
        check_target(self.path)
        for _ in range(10):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
            except OSError as exc:
                raise MmacError(f"{self.path}: cannot create the output folder's lock ({exc.strerror or exc})") from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_holder(fd)
                os.close(fd)
                if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise MmacError(f"{self.path}: cannot lock the output folder ({exc.strerror or exc})") from exc
                raise MmacError(f"{self.path.parent}: the output folder is in use by another mmac run ({holder}); "
                                "wait for it to finish, or choose another output folder") from None
            try:  # the file we locked may have been removed by its previous holder meanwhile
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            info = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%d %H:%M:%S %z"),
                    "command": self.command}
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(info).encode(), 0)
            self._fd = fd
            return
        raise MmacError(f"{self.path}: cannot lock the output folder (its lock file keeps changing)")

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self._fd)  # (closing releases the flock)
        self._fd = None


def _read_holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        return (f"pid {info['pid']} on host {info['host']}, started {info['started']}"
                + (f": {info['command']}" if info.get("command") else ""))
    except (OSError, ValueError, KeyError, TypeError):
        return "holder unknown: its lock file is being written"
