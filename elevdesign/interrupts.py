"""Stop requests (SIGINT / Ctrl-C, SIGTERM) that must survive native solvers.

The CLI turns both signals into :class:`~elevdesign.errors.Interrupted`. Python code stops at
once; but CasADi checks for signals inside IPOPT and swallows the exception (the solve ends as
``NonIpopt_Exception_Thrown`` and the caller would carry on with the next start). So the
handler also records the request here (:func:`request_stop`), and code that calls a native
solver re-raises it afterwards (:func:`raise_if_stopped`).

Signals are process-wide, and so is this record: it is the one piece of process state in the
package, written only by the signal handler and cleared when the handler is removed.
"""

from __future__ import annotations

from .errors import Interrupted

__all__ = ["request_stop", "raise_if_stopped", "clear_stop", "stop_requested"]

_pending: list[int] = []


def request_stop(signum: int) -> None:
    """Record a stop request (the CLI's signal handler calls this, then raises).

    Parameters
    ----------
    signum : int
        The signal received.
    """
    _pending.append(int(signum))


def raise_if_stopped() -> None:
    """Raise :class:`~elevdesign.errors.Interrupted` if a stop was requested (after a native
    solver that may have swallowed it)."""
    if _pending:
        raise Interrupted(_pending[0])


def stop_requested() -> bool:
    """Whether a stop was requested (and not yet cleared)."""
    return bool(_pending)


def clear_stop() -> None:
    """Forget stop requests (when the command that received them has ended)."""
    _pending.clear()
