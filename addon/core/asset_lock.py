# SPDX-License-Identifier: GPL-3.0-or-later
"""One baker per asset across processes, and what killed bakes leave behind.

A bake holds an OS lock on ``.<name>.lock`` beside its asset: a second process wanting
the same asset waits, then finds the first one's file. The OS drops the lock of a
killed process, so a lock file left behind never blocks anyone; ``clean_leftovers``
removes such files, and the temporary files of killed bakes, once no one holds their
asset's lock (the cache runs it before each bake of a folder).
"""

import contextlib
import errno
import os
import time

from . import exr

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None
    import msvcrt

#: Longest wait for another process's bake of the same asset.
LOCK_TIMEOUT_SECONDS = 1800.0
#: How often a waiting process retries the lock.
LOCK_POLL_SECONDS = 0.05

_LOCK_SUFFIX = ".lock"
#: What a file system without locks answers; there the lock is skipped (atomic writes
#: still keep every file whole; two processes may then both bake the same asset).
_NO_LOCKS = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS}


class LockError(Exception):
    """An asset's lock cannot be taken (an unwritable folder, a holder that does not let
    go); the message names the path."""


def lock_path(target):
    return os.path.join(os.path.dirname(target), f".{os.path.basename(target)}{_LOCK_SUFFIX}")


def _try_lock(handle):
    """Take the OS lock on an open file without waiting; True when taken."""
    try:
        if fcntl is not None:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            msvcrt.locking(handle, msvcrt.LK_NBLCK, 1)
    except (BlockingIOError, PermissionError):
        return False
    except OSError as error:
        if fcntl is None:  # msvcrt reports a held lock as a plain OSError (EDEADLOCK)
            return False
        if error.errno in _NO_LOCKS:
            return True
        raise
    return True


def _unlock(handle):
    with contextlib.suppress(OSError):  # a file system without locks has none to drop
        if fcntl is not None:
            fcntl.flock(handle, fcntl.LOCK_UN)
        else:
            os.lseek(handle, 0, os.SEEK_SET)  # msvcrt locks bytes from the current position
            msvcrt.locking(handle, msvcrt.LK_UNLCK, 1)


def _open_lock(path):
    folder = os.path.dirname(path)
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as error:
        raise LockError(f"{folder}: cannot write in the cache folder ({error.strerror})") from None


def _is_current(handle, path):
    """True when the locked file is still the one at ``path`` (its holder removes it
    when done, and a waiter may have locked the removed one)."""
    try:
        return os.path.samestat(os.fstat(handle), os.stat(path))
    except FileNotFoundError:
        return False


@contextlib.contextmanager
def locked(target, timeout=None):
    """Hold the lock of ``target``'s asset: one baker at a time, across processes.

    Waits up to ``timeout`` seconds (default ``LOCK_TIMEOUT_SECONDS``) for another
    holder, then raises LockError.
    """
    timeout = LOCK_TIMEOUT_SECONDS if timeout is None else timeout
    path = lock_path(target)
    deadline = time.monotonic() + timeout
    while True:
        handle = _open_lock(path)
        if _try_lock(handle):
            if _is_current(handle, path):
                break
            _unlock(handle)
        os.close(handle)
        if time.monotonic() > deadline:
            raise LockError(f"{target}: another process has been baking it for over "
                            f"{timeout:g} s (lock {path})")
        time.sleep(LOCK_POLL_SECONDS)
    try:
        os.ftruncate(handle, 0)
        os.write(handle, f"{os.getpid()}\n".encode())  # for a person wondering who holds it
        yield
    finally:
        with contextlib.suppress(OSError):  # Windows cannot remove an open file: left for clean()
            os.unlink(path)
        _unlock(handle)
        os.close(handle)


def _holder(path):
    """The pid written in a lock file whose lock someone holds, else None (free, gone,
    or not yet written by its new holder, who then has no temporary file yet)."""
    folder, name = os.path.split(path)
    try:
        with locked(os.path.join(folder, name[1:-len(_LOCK_SUFFIX)]), timeout=0.0):
            return None
    except LockError:
        pass
    try:
        with open(path, encoding="ascii", errors="replace") as handle:
            text = handle.read().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def clean_leftovers(folder):
    """Remove lock files, and temporary files of killed bakes, whose asset no one is
    baking; returns their paths.

    A temporary file (``exr.temporary_prefix``: ``.<target>.tmp-<pid>-…``) is a running
    bake's while its pid holds a lock of the folder (a bake writes its atlas, tables and
    tiles under its atlas's lock, this process's own too); otherwise its writer died. One
    without a pid (an earlier version's) is a running bake's while its target's lock is
    held. The folder is listed before the locks are asked, so a file that appears
    meanwhile is not seen.
    """
    entries = [entry for entry in sorted(os.scandir(folder), key=lambda e: e.name)
               if entry.name.startswith(".") and entry.is_file()]
    locks = [entry.path for entry in entries if entry.name.endswith(_LOCK_SUFFIX)]
    holders = {pid for pid in map(_holder, locks) if pid is not None}
    removed = []
    for entry in entries:
        name = entry.name
        if name.endswith(_LOCK_SUFFIX):
            target = name[1:-len(_LOCK_SUFFIX)]
        elif exr.TEMPORARY_MARK in name and name.endswith(".exr"):
            target = name[1:].rpartition(exr.TEMPORARY_MARK)[0]
            pid = _writer_pid(name)
            if pid is not None:  # its writer bakes under a lock it holds, or is gone
                if pid not in holders:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(entry.path)
                    removed.append(entry.path)
                continue
        else:
            continue
        try:
            with locked(os.path.join(folder, target), timeout=0.0):
                if entry.path != lock_path(os.path.join(folder, target)):
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(entry.path)
        except LockError:
            continue  # a bake is running: its files are not leftovers
        removed.append(entry.path)
    for name in UNLOCKED_SUBFOLDERS:
        removed += _dead_writers_files(os.path.join(folder, name))
    return removed


def _writer_pid(name):
    """The pid in a temporary file's name (``exr.temporary_prefix``), None where it names
    none (an earlier version's)."""
    pid = name.rpartition(exr.TEMPORARY_MARK)[2].split("-", 1)[0]
    return int(pid) if pid.isdigit() else None


#: Subfolders of a bake folder whose files are written without a lock (an image's packed
#: bytes, the pixels of an image held in memory), each through a temporary file named by
#: ``exr.temporary_prefix``.
UNLOCKED_SUBFOLDERS = ("packed", "memory")


def _alive(pid):
    """Whether a process of this pid runs (on this machine)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # someone else's, or not to be asked: keep its files
    return True


def _dead_writers_files(folder):
    """Remove the temporary files in ``folder`` whose writer is no longer running; returns
    their paths. No lock guards these writes, so the writer's pid alone tells."""
    removed = []
    if not os.path.isdir(folder):
        return removed
    for entry in sorted(os.scandir(folder), key=lambda e: e.name):
        if not (entry.name.startswith(".") and exr.TEMPORARY_MARK in entry.name
                and entry.is_file()):
            continue
        pid = _writer_pid(entry.name)
        if pid is not None and not _alive(pid):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(entry.path)
            removed.append(entry.path)
    return removed
