# SPDX-License-Identifier: GPL-3.0-or-later
"""Files the commands write are whole or absent, also when the command is stopped.

Every file is written under a temporary name and renamed (``replacing``); Ctrl-C or
SIGTERM removes the temporary files being written and ends the process at once
(``stop_at_once_on_interrupt``). No bpy here.
"""

import contextlib
import os
import signal
import threading

#: Temporary files being written now: an interruption removes them before exiting.
_being_written = set()


@contextlib.contextmanager
def replacing(path):
    """Yield a temporary name beside ``path``; on success it becomes ``path`` (one
    rename), on failure or interruption it is removed: ``path`` is never half-written."""
    directory, name = os.path.split(os.path.abspath(path))
    stem, extension = os.path.splitext(name)
    temporary = os.path.join(directory, f".{stem}.{os.getpid()}.tmp{extension}")
    _being_written.add(temporary)
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        _being_written.discard(temporary)
        if os.path.exists(temporary):
            os.remove(temporary)


#: Exit statuses of the signals that stop a command (128 + the signal's number).
STOP_SIGNALS = {signal.SIGINT: 130, signal.SIGTERM: 143}


@contextlib.contextmanager
def stop_at_once_on_interrupt():
    """Ctrl-C (or a farm manager's SIGTERM) ends the command at once.

    A render is one long C call: Python's own handler would run only after it, and
    Cycles' Python swallows the KeyboardInterrupt, so the render went on to the last
    frame. Here the signal wakes a thread (``signal.set_wakeup_fd`` writes from C at
    once), which removes the temporary files being written and ends the process:
    finished frames stay, and no file is left half-written.
    """
    wake_read, wake_write = os.pipe()
    os.set_blocking(wake_write, False)
    console = os.dup(2)  # stderr may be sent to Blender's log when the signal comes
    previous = {number: signal.signal(number, lambda *_: None) for number in STOP_SIGNALS}
    previous_fd = signal.set_wakeup_fd(wake_write, warn_on_full_buffer=False)

    def watch():
        received = os.read(wake_read, 1)
        if not received:
            return  # the command ended: the pipe was closed
        for temporary in list(_being_written):
            with contextlib.suppress(OSError):
                os.remove(temporary)
        os.write(console, (b"\n" if os.isatty(console) else b"") + b"error: interrupted\n")
        os._exit(STOP_SIGNALS.get(received[0], 130))

    watcher = threading.Thread(target=watch, name="interrupt watcher", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        signal.set_wakeup_fd(previous_fd)
        for number, handler in previous.items():
            signal.signal(number, handler)
        os.close(wake_write)
        watcher.join()
        os.close(wake_read)
        os.close(console)
