"""Running a native reader where its crash cannot take the process down.

Open3D, lazrs, libE57 and IfcOpenShell are C++ or Rust: on some corrupt files they segfault or abort, which no
`except` can catch, and in the review server that would end the session of every browser. `run_contained` runs
such a call in a child process forked from a clean forkserver (none of the app's threads or sockets) and turns a
death by signal into a `NativeCrash`. The child's progress updates are relayed, so the caller's progress bar
moves and its Cancel stops the child.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

from pipeline.errors import AsisError, Cancelled
from pipeline.progress import Progress

P = ParamSpec("P")
R = TypeVar("R")

_CONTEXT = multiprocessing.get_context("forkserver")
_PRELOAD = ["numpy", "pipeline.errors", "pipeline.progress"]
_CONTEXT.set_forkserver_preload(_PRELOAD)

_POLL_S = 0.2


def preload(module: str) -> None:
    """Have children start with `module` imported (a reader's heavy imports, paid once instead of per call);
    no effect once the forkserver runs, which is only slower."""
    if module not in _PRELOAD:
        _PRELOAD.append(module)
        _CONTEXT.set_forkserver_preload(_PRELOAD)


class NativeCrash(AsisError):
    """A native library died on a file; the file is corrupt in a way its reader does not check."""

    def __init__(self, path: Path | str, reader: str, how: str) -> None:
        self.path, self.reader, self.how = Path(path), reader, how
        super().__init__(f"{self.path.name}: {reader} crashed reading this file ({how}): the file is corrupt")

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.path, self.reader, self.how)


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
    receiving, sending = _CONTEXT.Pipe(duplex=False)
    child = _CONTEXT.Process(target=_child, args=(sending, function, args, progress is not None), daemon=True)
    child.start()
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
            try:
                kind, value = receiving.recv()
            except EOFError:
                child.join()
                raise NativeCrash(path, reader, _how_it_ended(child)) from None
            if kind == "progress":
                if progress is not None:
                    progress.update(*value)
                continue
            if kind == "error":
                raise value
            return value
    finally:
        receiving.close()
        if child.is_alive():
            child.kill()
        child.join()


def _child(channel: Connection, function: Callable[..., Any], args: tuple[Any, ...], relay: bool) -> None:
    try:
        kwargs = {"progress": _RelayedProgress(channel)} if relay else {}
        channel.send(("result", function(*args, **kwargs)))
    except Exception as error:  # every failure goes back to the caller, who decides what it means
        try:
            channel.send(("error", error))
        except Exception:  # an exception that does not pickle still reaches the caller as its text
            channel.send(("error", RuntimeError(f"{type(error).__name__}: {error}")))
    finally:
        channel.close()


def _how_it_ended(child: multiprocessing.process.BaseProcess) -> str:
    child.join(timeout=5)
    code = child.exitcode
    if code is not None and code < 0:
        return signal.Signals(-code).name
    return f"exit status {code}" if code is not None else "it stopped answering"
