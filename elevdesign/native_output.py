"""What native libraries print behind Python's back (file descriptors 1 and 2).

- qpOASES prints its copyright banner when CasADi makes its first memory, before
  ``printLevel = "none"`` applies: :func:`silenced_native_stdout` around that moment.
- CasADi prints ``WARNING("KeyboardInterruptException")`` when Ctrl-C interrupts IPOPT (and
  then returns normally): :func:`stop_notices_filtered` passes IPOPT's stderr on without it
  when a stop was requested, so that a stopped command says so in its one line.

The file descriptors themselves are redirected (not ``sys.stdout`` / ``sys.stderr``), only
for the duration of the native call, and everything else written meanwhile is passed on.
"""

from __future__ import annotations

import ctypes
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["silenced_native_stdout", "stop_notices_filtered"]


def _flush_c_stdout() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no C library to flush
        pass


@contextmanager
def silenced_native_stdout() -> Iterator[None]:
    """Send file descriptor 1 to the null device for the duration of the block.

    Python's own buffered output is flushed first, and the C library's on the way out, so
    nothing written before or after the block is lost or silenced.
    """
    fd = 1                                # the process's stdout, whatever sys.stdout is now
    sys.stdout.flush()
    _flush_c_stdout()
    saved = os.dup(fd)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, fd)
        yield
    finally:
        _flush_c_stdout()
        os.dup2(saved, fd)
        os.close(null)
        os.close(saved)


#: what CasADi prints when a stop request (SIGINT/SIGTERM) interrupts IPOPT, which then
#: returns normally; the command's own "stopped by ..." line says it once
_INTERRUPT_NOTICE = "KeyboardInterruptException"


@contextmanager
def stop_notices_filtered(stop_requested: Callable[[], bool]) -> Iterator[None]:
    """Capture what native code writes to stderr during the block and pass it on afterwards,
    without CasADi's interrupt notice when a stop was requested (the command reports the stop
    in one line of its own).

    Parameters
    ----------
    stop_requested : callable
        Returns whether a stop (SIGINT / SIGTERM) arrived during the block.
    """
    fd = 2                                # the process's stderr, whatever sys.stderr is now
    sys.stderr.flush()
    _flush_c_stdout()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), fd)
        try:
            yield
        finally:
            _flush_c_stdout()
            os.dup2(saved, fd)
            os.close(saved)
            capture.seek(0)
            text = capture.read().decode("utf-8", "replace")
            if stop_requested():
                text = "".join(line for line in text.splitlines(keepends=True)
                               if _INTERRUPT_NOTICE not in line)
            if text:
                os.write(fd, text.encode("utf-8"))
