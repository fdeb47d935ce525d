"""SIGINT and SIGTERM, from a command's first instruction to its last.

A signal is taken in one of three ways, by where the program is:

- **at once** (the whole command, :func:`install` / :func:`installed`): the handler raises
  :class:`~iakt_cli.errors.InterruptedAtOnce` where the program is; what it holds is released on
  the way out (output locks, ``.part`` files, worker pools) and the CLI prints one line and exits
  130. InterruptedAtOnce is a KeyboardInterrupt, which no ``except Exception`` takes for an error
  of its own (an MCAP reader's "corrupt file"). Inside an import the raise waits for the import's
  end: an extension module interrupted in its initialisation fails as an ImportError
  ("initialization failed"), which would read as a bug.
- **held** (:func:`held`): a signal inside the block is raised at the block's end (the compiled
  loop's bookkeeping after a run of ticks: the rows of the ticks already simulated reach the log).
- **at a tick boundary** (:func:`stop_at_tick_boundary`): the first signal only sets a flag; the
  simulation loop calls :func:`check` once per tick, which raises
  :class:`~iakt_cli.errors.Interrupted` between two steps. Nothing is interrupted half-way (a
  numba kernel, a chunk being compressed, a rename), so the run closes its log as
  ``.incomplete.mcap`` with an ``iakt.status`` record, writes its summary with status
  ``"interrupted"`` and exits with 130. A second signal while the first is pending is raised at
  once (the usual "press Ctrl-C twice"). A signal after the block's last check (its wrap-up) is
  raised at the block's end, or, when the command's run had already written its summary as
  complete, only noted (:func:`late`): the command finishes and says so.

A run of ``iakt run`` in a worker (a local process, a Dask worker's thread) is asked to stop by
:func:`request_stop` (its stop watch saw the runner's stop file, the runner's end, its task
cancelled); :func:`check` raises that request in the run's thread only, at its next tick.
SIGKILL cannot be caught.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

from iakt_cli.errors import Interrupted, InterruptedAtOnce

HANDLED = (signal.SIGINT, signal.SIGTERM)
RECHECK_S = 0.01  # [s] how often a signal deferred to an import's end looks whether it ended
PAUSE_SLICE_S = 0.02  # [s] the longest sleep of pause() between two looks at the pending signals

_pending: list[str] = []  # names of the signals received and not yet acted on
_complete = [False]  # a run of this command has written its summary as complete
_held = [0]  # depth of held() blocks: a signal waits for the block's end
_tick = [False]  # inside stop_at_tick_boundary: the first signal waits for check()
_late: list[str] = []  # a signal after the command's run was complete (its wrap-up)
_requests: dict[int, str] = {}  # thread id -> why the run in that thread is asked to stop
_alarm: list[Any] = []  # SIGALRM's handler before a deferral re-armed it
_MAIN = threading.main_thread().ident


def _waits() -> bool:
    """Whether the newest pending signal waits (a held block, or the first one at a tick
    boundary, which check() takes) instead of being raised at once."""
    return bool(_held[0]) or (_tick[0] and len(_pending) == 1)


def _in_import(frame: FrameType | None) -> bool:
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib._bootstrap"):
            return True
        frame = frame.f_back
    return False


def _raise_pending() -> None:
    name = _pending[-1]
    _pending.clear()
    raise InterruptedAtOnce(name)


def _handler(signum: int, frame: FrameType | None) -> None:
    _pending.append(signal.Signals(signum).name)
    if _waits():
        return
    if _in_import(frame):  # raised by _recheck once the import is done
        if not _alarm:
            _alarm.append(signal.signal(signal.SIGALRM, _recheck))
        signal.setitimer(signal.ITIMER_REAL, RECHECK_S)
        return
    _raise_pending()


def _recheck(signum: int, frame: FrameType | None) -> None:
    """SIGALRM after a signal deferred to an import's end: raise it once the import is done."""
    if _pending and not _waits() and _in_import(frame):
        signal.setitimer(signal.ITIMER_REAL, RECHECK_S)
        return
    before = _alarm.pop() if _alarm else None
    signal.signal(signal.SIGALRM, signal.SIG_DFL if before is None else before)
    if _pending and not _waits():
        _raise_pending()


def install() -> None:
    """Take both signals at once from here on (the console entry point's first instruction;
    main thread only)."""
    for s in HANDLED:
        signal.signal(s, _handler)


@contextmanager
def installed() -> Iterator[None]:
    """:func:`install` for the ``with`` block, the previous handlers back after it (a command run
    in-process, as the tests do); nothing to do where they are installed already."""
    if threading.current_thread() is not threading.main_thread() or all(
        signal.getsignal(s) is _handler for s in HANDLED
    ):
        yield
        return
    old = {s: signal.getsignal(s) for s in HANDLED}
    install()
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def ignore(late_note: str | None = None) -> None:
    """Ignore both signals from here on: the command's outcome is decided and its last line is
    being printed, or the interpreter is shutting down (a command run in-process gets its
    handlers back from :func:`installed`). ``late_note``: a signal that comes now still writes it
    on stderr, once (a finished command's "interrupted after the run had finished")."""
    if threading.current_thread() is not threading.main_thread():
        return
    handler: Any = signal.SIG_IGN
    if late_note is not None:
        said = [False]

        def handler(signum: int, frame: FrameType | None) -> None:
            if not said[0]:
                said[0] = True
                os.write(2, f"{late_note}\n".encode())

    for s in HANDLED:
        signal.signal(s, handler)


@contextmanager
def held() -> Iterator[None]:
    """A block no signal breaks into; one that came is raised at the block's end (at a tick
    boundary the first signal is left for :func:`check`, as everywhere there)."""
    _held[0] += 1
    try:
        yield
    finally:
        _held[0] -= 1
    if _pending and not _waits():
        _raise_pending()


def check() -> None:
    """Raise :class:`Interrupted` if SIGINT or SIGTERM arrived since the last check (in the main
    thread, which the signals reach: a run in another thread, a Dask worker's in the runner's
    process, leaves them to it), or this thread's run was asked to stop (:func:`request_stop`)."""
    if _pending and threading.get_ident() == _MAIN:
        name = _pending[0]
        _pending.clear()
        raise Interrupted(name)
    if _requests:
        why = _requests.pop(threading.get_ident(), None)
        if why is not None:
            raise Interrupted(why)


def pending() -> bool:
    return bool(_pending)


def pause(seconds: float) -> None:
    """Sleep ``seconds`` [s] (a live run's pacing, :mod:`iakt_cli.live`), ending early once a
    signal is pending or this thread's run was asked to stop: the caller's next :func:`check`
    takes it. (A signal at a tick boundary only sets a flag, and the sleep it cuts into goes on
    for the rest of its slice, :data:`PAUSE_SLICE_S` at most.)"""
    end = time.monotonic() + seconds
    me = threading.get_ident()
    while not _pending and me not in _requests:
        left = end - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, PAUSE_SLICE_S))


def request_stop(thread_id: int, why: str) -> None:
    """Ask the run in thread ``thread_id`` to stop at its next tick: its :func:`check` raises
    ``Interrupted(why)`` (``why`` as a signal name: the log's reason reads "interrupted (WHY)")."""
    _requests[thread_id] = why


def forget_request(thread_id: int) -> None:
    """Drop a stop request the run in ``thread_id`` did not take (it ended first)."""
    _requests.pop(thread_id, None)


@contextmanager
def stop_at_tick_boundary() -> Iterator[None]:
    """Route SIGINT and SIGTERM to the flag for the ``with`` block (main thread only; elsewhere
    the handling stays as it is)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in HANDLED}
    was = _tick[0]
    _tick[0] = True
    for s in HANDLED:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        _tick[0] = was
        for s, h in old.items():
            signal.signal(s, h)
        after_last_check = _pending[:1]
        _pending.clear()
    if after_last_check:  # came after the block's last check() (an exception took the rest)
        if completed():
            _late[:] = after_last_check
        else:
            raise InterruptedAtOnce(after_last_check[0])


def stop_reason(exc: BaseException) -> str:
    """The ``reason`` a log's ``iakt.status`` records for a run that ended with ``exc``."""
    if isinstance(exc, Interrupted | KeyboardInterrupt):
        return f"interrupted ({getattr(exc, 'signal_name', '') or 'SIGINT'})"
    return f"{exc.__class__.__name__}: {exc}"


def run_status(exc: BaseException) -> str:
    """The ``status`` a summary records for a run that ended with ``exc``."""
    if isinstance(exc, Interrupted | KeyboardInterrupt):
        return "interrupted"
    return f"stopped: {exc.__class__.__name__}: {exc}"


@contextmanager
def summary_status(path: Path, summary: Callable[[str], dict[str, Any]]) -> Iterator[None]:
    """Write ``summary(status)`` (a run's ``summary.json`` as it stands, with that ``status``)
    when the block ends: ``status`` is ``"complete"``, or :func:`run_status` of the exception
    that ended it, which is re-raised."""
    from iakt_cli.atomic import write_json_atomic

    try:
        yield
    except BaseException as exc:
        write_json_atomic(path, summary(run_status(exc)))
        raise
    write_json_atomic(path, summary("complete"))
    _complete[0] = True


def new_command() -> None:
    """Forget an earlier command's completion and late signal (one process may run several, as
    the tests do)."""
    _complete[0] = False
    _late.clear()


def completed() -> bool:
    """Whether the command's run wrote its summary as complete: an interrupt after that (while
    its table is printed, say) stopped nothing, and the command says so and exits 0."""
    return _complete[0]


def late() -> bool:
    """Whether a signal came after the command's run was complete, in the wrap-up of its
    tick-boundary block (the command finished; it says so)."""
    return bool(_late)
