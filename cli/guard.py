"""The ``luxsim`` error contract: every way a command can end, as one exit status and one line.

See ``docs/error-contract.md``.  ``run_guarded`` wraps a subcommand: luxsim's own errors, OS
errors, interrupts and anything unexpected become one line on stderr and a documented status;
``--debug`` re-raises instead, so the traceback is printed.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Callable

from luxsim.errors import LuxsimError

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "EXIT_NOT_CONVERGED", "EXIT_INTERNAL", "EXIT_INTERRUPTED",
           "EXIT_TERMINATED", "run_guarded", "Terminated", "install_sigterm", "restore_sigterm"]

EXIT_OK = 0
#: A verdict: a validation case failed, or calibrated readings are inconsistent.
EXIT_FAILED = 1
#: Bad input (stage, photometric file, CSV, command-line value); also argparse's own status.
EXIT_BAD_INPUT = 2
#: The radiosity solve stopped before its residual met the tolerance (results are written).
EXIT_NOT_CONVERGED = 3
#: An unexpected exception: a bug in luxsim (or the machine ran out of memory).
EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

PREFIX = "luxsim: error: "


class Terminated(BaseException):
    """Raised in the main thread by the SIGTERM handler (a BaseException, like KeyboardInterrupt,
    so no ``except Exception`` swallows it); writers clean their temporary files on the way out."""


#: Set by the SIGTERM handler: an exception that follows it is its consequence (a library that
#: caught the ``Terminated`` and raised its own error, e.g. USD's module loader interrupted while
#: it imports), so the run still ends as terminated (143), not as bad input or a bug.
_SIGTERM_SEEN = [False]


#: How long after a SIGTERM that landed in a finaliser or an import it is sent again, in seconds:
#: long enough for the finaliser (and the hook) to return, short against any stage of a solve.
RESEND_DELAY_S = 0.02


def _resend_sigterm() -> None:
    """Send SIGTERM to this process again in :data:`RESEND_DELAY_S` (a daemon timer)."""
    resend = threading.Timer(RESEND_DELAY_S, os.kill, (os.getpid(), signal.SIGTERM))
    resend.daemon = True
    resend.start()


def _in_import(frame) -> bool:
    """Whether ``frame`` or a caller runs the import machinery (``<frozen importlib._bootstrap>``)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _on_sigterm(signum, frame):  # pragma: no cover - exercised by the SIGTERM subprocess tests
    _SIGTERM_SEEN[0] = True
    if _in_import(frame):
        # USD imports its Python modules from C++ (Tf's script-module loader): an exception raised
        # there is printed as a warning with its traceback and dropped, and the run goes on (CI
        # caught it once).  An import is short: the signal is sent again a moment later.
        _resend_sigterm()
        return
    raise Terminated()


#: The ``sys.unraisablehook`` that :func:`install_sigterm` wrapped (restored by :func:`restore_sigterm`).
_PREVIOUS_UNRAISABLEHOOK = [None]


def _on_unraisable(hook_args) -> None:
    """A SIGTERM that lands in a finaliser (``__del__``, a weakref callback, e.g. matplotlib's while
    a figure is freed) raises :class:`Terminated` where Python prints "Exception ignored" with a
    traceback and drops it, and the run would go on as if nothing had been asked.  Instead: nothing
    printed, and the signal sent again a moment later, so it lands in the running code."""
    if isinstance(hook_args.exc_value, Terminated):
        _resend_sigterm()
        return
    (_PREVIOUS_UNRAISABLEHOOK[0] or sys.__unraisablehook__)(hook_args)


def _terminated(err_out) -> int:
    print("luxsim: terminated (SIGTERM)", file=err_out)
    return EXIT_TERMINATED


def install_sigterm():
    """Turn SIGTERM into :class:`Terminated` (only in the main thread; elsewhere nothing).

    Returns the previous handler (``None`` when nothing was installed), for :func:`restore_sigterm`.
    """
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (e.g. main() called from a worker thread in tests)
        return None
    if sys.unraisablehook is not _on_unraisable:
        _PREVIOUS_UNRAISABLEHOOK[0] = sys.unraisablehook
        sys.unraisablehook = _on_unraisable
    return previous


def restore_sigterm(previous) -> None:
    """Put back the handler :func:`install_sigterm` replaced (main() called in-process, e.g. tests)."""
    if previous is None:
        return
    try:  # a SIGTERM arriving meanwhile waits, then meets the restored handler (no stray Terminated)
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    except (AttributeError, OSError, ValueError):  # pragma: no cover
        old_mask = None
    try:
        signal.signal(signal.SIGTERM, previous)
        if sys.unraisablehook is _on_unraisable:
            sys.unraisablehook = _PREVIOUS_UNRAISABLEHOOK[0] or sys.__unraisablehook__
    except ValueError:
        pass
    finally:
        if old_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def run_guarded(fn: Callable[[], int], debug: bool = False, stderr=None) -> int:
    """Run ``fn`` and map how it ended to an exit status and at most one line on stderr.

    Parameters
    ----------
    fn : callable returning int
        The subcommand.
    debug : bool
        Re-raise unexpected exceptions (the traceback is printed) instead of the one line.
    stderr : file, optional
        Default ``sys.stderr`` (looked up at call time so tests can capture it).

    Returns
    -------
    int
        The exit status (see the ``EXIT_*`` constants).
    """
    err_out = stderr or sys.stderr
    _SIGTERM_SEEN[0] = False
    try:
        return fn()
    except Terminated:
        return _terminated(err_out)
    except LuxsimError as err:
        if _SIGTERM_SEEN[0]:
            return _terminated(err_out)
        if debug:
            raise
        print(PREFIX + _one_line(err), file=err_out)
        return EXIT_BAD_INPUT
    except OSError as err:  # e.g. an output folder that cannot be written, a disk that is full
        if _SIGTERM_SEEN[0]:
            return _terminated(err_out)
        if debug:
            raise
        where = f"{err.filename}: " if err.filename else ""
        print(PREFIX + _one_line(f"{where}{err.strerror or err}"), file=err_out)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("luxsim: interrupted", file=err_out)
        return EXIT_INTERRUPTED
    except MemoryError as err:
        if debug:
            raise
        print(PREFIX + _one_line(f"out of memory ({type(err).__name__}: {err}); use a coarser --patch-edge or "
                                 f"--quality draft (rerun with --debug for the traceback)"), file=err_out)
        return EXIT_INTERNAL
    except Exception as err:  # the top-level guard: a bug, never a traceback by default
        if _SIGTERM_SEEN[0]:
            return _terminated(err_out)
        if debug:
            raise
        where = ""
        tb = err.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        if tb is not None:
            code = tb.tb_frame.f_code
            where = f" in {code.co_name} ({code.co_filename.rsplit('/', 1)[-1]}:{tb.tb_lineno})"
        print(PREFIX + _one_line(f"internal error {type(err).__name__}: {err}{where}; this is a bug in luxsim "
                                 f"- rerun with --debug for the traceback"), file=err_out)
        return EXIT_INTERNAL
