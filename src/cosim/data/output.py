"""Writing result files safely (atomically, under a per-folder lock), and reading input files
of bounded size.

Every result file (run CSVs, figures, tables, design records, sweep summaries) is written to a
temporary file with a per-process unique name in the same folder and renamed over the target
when complete. An interrupt (Ctrl-C, SIGTERM, a crash) mid-write leaves the previous complete
file, never a truncated one that looks like a shorter valid result; two processes writing one
file never mix their bytes (the last complete one wins).

:func:`folder_lock` serialises processes that write a *set* of files into one folder (a run's
CSV and its figures, a build's FMUs and their cache record), so the set is always one run's.

A target that exists and is not a regular file (``/dev/null``, a FIFO, ``/dev/stdout``) is
written in place: renaming over it would replace the device with a file. :func:`read_text`
reads a text file of at most a given size, so that ``/dev/zero`` or a runaway file given as a
parameter file is an error instead of filling the memory.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from cosim.errors import CosimUserError


class OutputError(CosimUserError):
    """A result file or folder cannot be written."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()  # what open() would give a new file


def atomic_write(path: str | Path, write: Callable[[IO[Any]], None], *, binary: bool = False,
                 what: str = "file") -> Path:
    """Create ``path`` by ``write(fh)`` on a temporary file renamed over it when complete.

    The folder is created if needed. Raises :class:`OutputError` naming the path (``what``
    says what it is; "" says nothing) when it cannot be written; the temporary file is
    removed on any failure or interrupt, and the previous ``path`` is left as it was.
    """
    path = Path(path)
    tmp: str | None = None
    made: str | None = None
    try:
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory", str(path))
        if path.exists() and not path.is_file():  # a device or a FIFO: in place
            with open(path, "wb" if binary else "w", **({} if binary else {
                    "newline": "", "encoding": "utf-8"})) as fh:
                write(fh)
            return path
        if path.parent.exists() and not path.parent.is_dir():
            raise NotADirectoryError(20, "is a file, not a folder", str(path.parent))
        path.parent.mkdir(parents=True, exist_ok=True)
        # the name is held before the file exists, so that an interrupt at any moment of its
        # creation (inside mkstemp it would be lost) leaves nothing behind
        tmp = made = _temporary_name(path)
        _PARTIAL[made] = os.getpid()
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0),
                     0o600)
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {
                "newline": "", "encoding": "utf-8"})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        said = f" {what}" if what else ""
        raise OutputError(f"{path}: cannot write{said} ({exc.strerror or exc})") from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if made is not None:
            _PARTIAL.pop(made, None)
    return path


def _temporary_name(path: Path) -> str:
    """A fresh ``.NAME.XXXXXXXX.tmp`` beside ``path`` (created with O_EXCL by the caller):
    four random bytes from os.urandom (what secrets.token_hex takes, without importing
    secrets, hmac and base64 for it)."""
    return str(path.parent / f".{path.name}.{os.urandom(4).hex()}.tmp")


#: The temporary files of the writes in progress -> the pid writing them (a forked worker
#: inherits its parent's entries, which are not its own to remove).
_PARTIAL: dict[str, int] = {}


def remove_partial_files() -> None:
    """Remove the temporary files of the writes in progress in this process: what a worker
    stopped mid-write (SIGTERM, :mod:`cosim.data.processes`) would otherwise leave behind."""
    me = os.getpid()
    for tmp, pid in list(_PARTIAL.items()):
        if pid == me:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            del _PARTIAL[tmp]


#: The largest input text file read whole (parameter files, scenarios, specs, records).
MAX_TEXT_BYTES = 16 * 2**20


def special_file(path: str | Path) -> str | None:
    """What ``path`` is when it is not a regular file ("a FIFO", "a device", "a folder", "a
    socket"), else None; raises FileNotFoundError (OSError) like ``os.stat``. An input is
    checked by type before it is opened: opening a FIFO blocks until a writer comes."""
    import stat

    mode = os.stat(path).st_mode
    if stat.S_ISREG(mode):
        return None
    return ("a FIFO" if stat.S_ISFIFO(mode) else "a folder" if stat.S_ISDIR(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def read_text(path: str | Path, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of ``path`` (a byte-order mark is dropped), at most ``limit`` bytes.

    Raises OSError and UnicodeDecodeError like ``Path.read_text``, and ValueError when the
    file is larger than ``limit`` or is not a regular file (a FIFO would block the open
    forever, a device such as /dev/zero never end), checked by type before it is opened."""
    kind = special_file(path)
    if kind:
        raise ValueError(f"{kind}, not a regular file")
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"larger than {limit // 2**20} MiB")
    return data.decode("utf-8-sig")


def write_text(path: str | Path, text: str, what: str = "file") -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda fh: fh.write(text), what=what)


def write_bytes(path: str | Path, data: bytes, what: str = "file") -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda fh: fh.write(data), binary=True, what=what)


def output_folder(folder: str | Path, what: str = "results") -> Path:
    """``folder``, created if needed and checked to take files, before any work is done for
    it (so that a bad --out is a one-line error at once, not after the computation)."""
    folder = Path(folder)
    try:
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError(20, "is a file, not a folder", str(folder))
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        # the folder named, not the probe file inside it (a user never gave that name)
        raise OutputError(f"{folder}: cannot write {what} there "
                          f"({exc.strerror or exc})") from None
    return folder


@contextlib.contextmanager
def folder_lock(folder: str | Path, *, wait: bool = True, what: str = "writing") -> Iterator[None]:
    """An exclusive lock on ``folder`` between processes (flock on the folder itself, so it
    leaves no file behind).

    ``wait`` False raises :class:`OutputError` at once when another process holds it. The
    lock goes with the process: a killed holder never leaves it held. Where the system has no
    such locks (not POSIX, or a file system that refuses them) this only checks the folder.
    """
    folder = output_folder(folder)
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot write there ({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise OutputError(f"{folder}: another cosim process is {what} there; wait for it "
                              "or choose another folder") from None
        except OSError:  # locks not supported here: unlocked, as before
            pass
        yield
    finally:
        os.close(fd)
