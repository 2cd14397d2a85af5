"""Running a native reader where its crash cannot take the process down.

Open3D, lazrs, libE57 and IfcOpenShell are C++ or Rust: on some corrupt files they segfault or abort, which no
`except` can catch, and in the review server that would end the session of every browser. `run_contained` runs
such a call in a child process forked from a clean forkserver (none of the app's threads or sockets) and turns a
death by signal into a `NativeCrash`. The child's progress updates are relayed, so the caller's progress bar
moves and its Cancel stops the child. The child's own output (library warnings, a Rust panic's message) goes to
/dev/null: the caller's one-line error is what the user sees.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import signal
import sys
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, TypeVar

from pipeline.errors import AsisError, Cancelled, os_cause
from pipeline.progress import Progress

R = TypeVar("R")

_CONTEXT = multiprocessing.get_context("forkserver")
_PRELOAD = ["numpy", "pipeline.errors", "pipeline.progress"]
_CONTEXT.set_forkserver_preload(_PRELOAD)

_POLL_S = 0.2

_usage = threading.local()
_MAIN_HIDDEN = threading.Lock()


def preload(*modules: str) -> None:
    """Import `modules` once in the forkserver, so each contained call does not pay their import (Open3D: ~1 s).

    Takes effect only before the first contained call of the process starts the forkserver.
    """
    _PRELOAD.extend(m for m in modules if m not in _PRELOAD)
    _CONTEXT.set_forkserver_preload(_PRELOAD)


def last_child_growth_mb() -> float:
    """How far the resident memory of this thread's last contained child grew above its start, in MB.

    The child's memory is not the caller's, so the fuzz suite's memory bound and the benchmarks read it here.
    """
    return float(getattr(_usage, "growth_mb", 0.0))


class NativeCrash(AsisError):
    """A native library died on a file; the file is corrupt in a way its reader does not check."""

    def __init__(self, path: Path | str, reader: str, how: str) -> None:
        self.path, self.reader, self.how = Path(path), reader, how
        super().__init__(f"{self.path.name}: {reader} crashed reading this file ({how}): the file is corrupt")

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.path, self.reader, self.how)


class ReaderStartError(AsisError):
    """The child process a native reader runs in could not be started: the machine's fault, not the file's.

    Not a `ScanError`, so `--skip-bad` stops instead of skipping every file for it.
    """

    def __init__(self, cause: str) -> None:
        self.cause = cause
        super().__init__(f"cannot start the reader process: {cause}")

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.cause,)


class _RelayedProgress(Progress):
    """The child's side of the caller's progress: updates go down the pipe."""

    def __init__(self, channel: Connection) -> None:
        super().__init__(lambda stage, fraction: channel.send(("progress", (stage, fraction))))


def run_contained(
    function: Callable[..., R],
    /,
    *args: Any,
    path: Path,
    reader: str,
    progress: Progress | None = None,
    timeout_s: float | None = None,
) -> R:
    """`function(*args, progress=...)` in a child process; its result or its `Exception` comes back.

    `function` and its result must pickle (module-level function; arrays are fine, a few hundred MB is a
    second). `progress`, when given, is passed to `function` as a keyword and relayed. `path` and `reader` name
    the file and the library in the error when the child dies (signal, abort, exit without an answer, or no
    answer within `timeout_s`).
    """
    _usage.growth_mb = 0.0
    receiving, sending = _CONTEXT.Pipe(duplex=False)
    child = _CONTEXT.Process(target=_child, args=(sending, function, args, progress is not None), daemon=True)
    try:
        _start_without_main(child)
    except (OSError, EOFError) as error:  # the forkserver could not be run or reached: no file is at fault
        receiving.close()
        raise ReaderStartError(os_cause(error) if isinstance(error, OSError) else "the forkserver ended") from None
    finally:
        sending.close()
    waited_s = 0.0
    try:
        while True:
            if not receiving.poll(_POLL_S):
                waited_s += _POLL_S
                if progress is not None and progress.cancelled:
                    raise Cancelled()
                if timeout_s is not None and waited_s > timeout_s:
                    raise NativeCrash(path, reader, f"no answer within {timeout_s:.0f} s")
                if not child.is_alive() and not receiving.poll(0):
                    raise NativeCrash(path, reader, _how_it_ended(child))
                continue
            kind, value = _receive(receiving, child, path, reader)
            if kind == "progress":
                if progress is not None:
                    progress.update(*value)
                continue
            if kind == "usage":
                _usage.growth_mb = value
                continue
            if kind == "crash":
                raise NativeCrash(path, reader, value)
            if kind == "error":
                raise value
            return value
    finally:
        receiving.close()
        if child.is_alive():
            child.kill()
        child.join()


def _receive(receiving: Connection, child: multiprocessing.process.BaseProcess, path: Path,
             reader: str) -> tuple[str, Any]:
    """The child's next message; a message that cannot be read back is a `NativeCrash` with its cause.

    The child's exception may pickle and still not unpickle (an `__init__` whose signature does not match its
    `args`), and a large result may not fit in memory: neither may reach the caller as a raw traceback.
    """
    try:
        kind, value = receiving.recv()
    except EOFError:
        child.join()
        raise NativeCrash(path, reader, _how_it_ended(child)) from None
    except MemoryError:
        raise NativeCrash(path, reader, "not enough memory to take its answer") from None
    except Exception as error:  # noqa: BLE001 - whatever unpickling the answer raised
        raise NativeCrash(path, reader, f"its answer could not be read back: {type(error).__name__}") from None
    return kind, value


def _start_without_main(child: multiprocessing.process.BaseProcess) -> None:
    """Start `child` without it re-importing the caller's `__main__`.

    multiprocessing makes every child import the main module first (`python -m app.cli` would load the whole
    app, about a second, in each child; a script without a `__main__` guard would run again and fail). The
    contained function lives in a library module, so the child needs none of it: the main module's name and
    file are hidden while the child's preparation data is taken.
    """
    main = sys.modules["__main__"]
    with _MAIN_HIDDEN:
        saved: dict[str, Any] = {name: main.__dict__.pop(name) for name in ("__spec__", "__file__")
                                 if name in main.__dict__}
        main.__spec__ = None
        try:
            child.start()
        finally:
            main.__dict__.pop("__spec__", None)
            main.__dict__.update(saved)


def _child(channel: Connection, function: Callable[..., Any], args: tuple[Any, ...], relay: bool) -> None:
    # Ctrl-C reaches the whole process group: the caller handles it (and kills this child), so here it must
    # not end the call as a "crash" of the reader
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _silence_output()
    start_kb = _resident_kb()
    try:
        kwargs = {"progress": _RelayedProgress(channel)} if relay else {}
        result = function(*args, **kwargs)
        _send_usage(channel, start_kb)
        channel.send(("result", result))
    except Exception as error:  # every failure goes back to the caller, who decides what it means
        _send_usage(channel, start_kb)
        try:
            channel.send(("error", error))
        except Exception:  # an exception that does not pickle still reaches the caller as its text
            channel.send(("error", RuntimeError(f"{type(error).__name__}: {error}")))
    except BaseException as error:  # a Rust panic (pyo3's PanicException) is no Exception: a crash
        channel.send(("crash", type(error).__name__))
    finally:
        channel.close()


def _silence_output() -> None:
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)


def _send_usage(channel: Connection, start_kb: int) -> None:
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    channel.send(("usage", max(0, peak_kb - start_kb) / 1024))


def _resident_kb() -> int:
    with open("/proc/self/statm") as stream:
        return int(stream.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)


def _how_it_ended(child: multiprocessing.process.BaseProcess) -> str:
    child.join(timeout=5)
    code = child.exitcode
    if code is not None and code < 0:
        return signal.Signals(-code).name
    return f"exit status {code}" if code is not None else "it stopped answering"
