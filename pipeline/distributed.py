"""Running a stage's independent pieces (one wall, one storey) as tasks on a Dask cluster: the one place that
knows Dask.

A stage hands `run_tasks` a module-level function and its items; without a cluster the function runs on each
item in-process, with one (`Cluster(workers=N)` starts a local cluster of N processes, `Cluster(scheduler=…)`
joins a running one) each item is a task and the results come back in item order. Either way it is the same
function on the same item, so the results are the same. Items are paths and small parameters, never big
arrays: a worker on another machine reads the project folder itself, so before the first task every worker is
asked whether it sees the paths the tasks read. A worker lost mid-task (killed, out of memory) has its task
rerun on another worker by the scheduler (up to `distributed.scheduler.allowed-failures` times); an exception
raised by a task is not retried (the same input fails the same way) and reaches the caller as raised.
Progress comes from the stream of completed tasks, and Cancel cancels the tasks still pending.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import re
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_EXCEPTION, CancelledError, ThreadPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from pipeline.errors import AsisError, Cancelled, first_line
from pipeline.progress import Progress

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

T = TypeVar("T")
R = TypeVar("R")

_POLL_S = 0.1
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
"""glibc's `mallopt` parameters (malloc.h)."""
SCHEDULER_ADDRESS = re.compile(r"(tcp|tls)://[^\s/:]+(:\d{1,5})?")
"""What `Cluster(scheduler=…)` takes: `tcp://HOST:PORT` (or `tls://`; the port defaults to Dask's 8786)."""


class ClusterError(AsisError):
    """The cluster cannot run the work: no scheduler answers, no worker joins, a worker cannot see the files."""


@dataclass(frozen=True)
class Cluster:
    """Where tasks run: a local cluster of `workers` processes, or the running cluster at `scheduler`."""

    workers: int | None = None
    """Worker processes of a local cluster (one thread each), ≥ 1."""
    scheduler: str | None = None
    """Address of a running scheduler, `tcp://HOST:PORT`."""
    timeout_s: float = 10.0
    """How long to wait for the scheduler to answer and for a first worker to join."""

    def __post_init__(self) -> None:
        if (self.workers is None) == (self.scheduler is None):
            raise ClusterError("a cluster is a number of local workers or a scheduler address: give one of the two")
        if self.workers is not None and self.workers < 1:
            raise ClusterError(f"a local cluster needs at least one worker, got {self.workers}")
        if self.scheduler is not None and not SCHEDULER_ADDRESS.fullmatch(self.scheduler):
            raise ClusterError(f"{self.scheduler!r} is not a scheduler address like tcp://HOST:8786")

    @property
    def name(self) -> str:
        """How messages name it: `scheduler tcp://HOST:8786`, `local cluster of 2 workers`."""
        if self.scheduler is not None:
            return f"scheduler {self.scheduler}"
        return f"local cluster of {self.workers} worker{'' if self.workers == 1 else 's'}"


class Connection:
    """An open cluster: a Dask client and, for `Cluster(workers=N)`, the local cluster it started.

    Open one to run several stages on the same workers (the server keeps one); `run_tasks` given a `Cluster`
    opens and closes its own.
    """

    def __init__(self, cluster: Cluster) -> None:
        from distributed import Client, LocalCluster

        self.cluster = cluster
        self._local: LocalCluster | None = None
        try:
            if cluster.workers is not None:
                # no dashboard, and the scheduler's HTTP endpoints on any free port (not 8787: another
                # cluster on the machine would make Dask warn)
                with _ctrl_c_held(), _environment_kept():
                    self._local = LocalCluster(n_workers=cluster.workers, threads_per_worker=1, processes=True,
                                               dashboard_address=None, silence_logs=logging.ERROR,
                                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
            try:
                self.client: Client = Client(self._local or cluster.scheduler, timeout=cluster.timeout_s)
            except (OSError, TimeoutError):
                raise ClusterError(f"{cluster.name}: no answer within {cluster.timeout_s:g} s") from None
            try:
                self.client.wait_for_workers(1, timeout=cluster.timeout_s)
            except (OSError, TimeoutError):
                raise ClusterError(f"{cluster.name}: no worker joined within {cluster.timeout_s:g} s") from None
        except BaseException:
            self.close()
            raise

    @property
    def address(self) -> str:
        """The scheduler's address (a local cluster's too): `asis detect --scheduler` can join it."""
        return str(self.client.scheduler_info()["address"])

    def close(self) -> None:
        """Disconnect; a local cluster's workers stop too."""
        client = self.__dict__.pop("client", None)
        if client is not None:
            client.close()
        if self._local is not None:
            self._local.close()
            self._local = None

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def check_reach(self, paths: Sequence[Path]) -> None:
        """Raise `ClusterError` naming the workers that cannot see one of `paths` (and the first such path)."""
        if not paths:
            return
        try:
            unseen: dict[str, str] = self.client.run(_first_unseen, [str(p) for p in paths])
        except ModuleNotFoundError as error:
            raise _not_installed(self, error) from None
        blind = sorted(worker for worker, path in unseen.items() if path)
        if blind:
            raise ClusterError(f"{self.cluster.name}: worker{'s' if len(blind) > 1 else ''} {', '.join(blind)} "
                               f"cannot see {unseen[blind[0]]}; the project folder must be at the same path on "
                               "every worker (a shared file system)")


LONG_TASKS = 1
"""The priority of a stage's tasks when they are few and long (a storey's pieces): when stages run together on one
cluster, these start first and the many short tasks (a face's detection) fill the workers' tail."""


def run_tasks(
    function: Callable[[T], R],
    items: Sequence[T],
    *,
    cluster: Cluster | Connection | None,
    progress: Progress | None = None,
    what: str = "tasks",
    reads: Sequence[Path] = (),
    priority: int = 0,
) -> list[R]:
    """`[function(item) for item in items]`, in-process or as one task per item on a cluster.

    Args:
        function: a module-level function (workers import it by name); its items and result must pickle.
        items: the tasks' inputs: paths and small parameters.
        cluster: None to run in-process; a `Cluster` to open (and close after) or an open `Connection`.
        progress: told `what` and the fraction of items done as they complete; its Cancel cancels the tasks
            not yet done and raises `Cancelled`.
        what: the stage, for progress and messages ("detecting").
        reads: files or folders the tasks read; every worker must see them, checked before the first task.
        priority: the scheduler runs queued tasks of a higher priority first (`LONG_TASKS`).

    Returns the results in the order of `items`. A task's exception is raised as it was raised in the task;
    a task that lost its worker too many times, a scheduler that goes away, a worker that cannot see `reads`
    raise `ClusterError`.
    """
    with connected(cluster) as connection:
        if connection is None:
            return _serial(function, items, progress, what)
        connection.check_reach(reads)
        return _on_cluster(connection, function, items, progress, what, priority)


def side_by_side(stages: Sequence[Callable[[], Any]], *, together: bool, progress: Progress) -> list[Any]:
    """Each stage's result, the stages run one after the other or, `together`, each in a thread of its own: stages
    whose tasks share one cluster then wait for no other's last task, the workers busy to the end (on a building,
    the free-standing objects' and floors' pieces beside the faces' detection). The first stage to fail cancels
    the others through `progress`, and its error is raised once they have stopped."""
    if not together:
        return [stage() for stage in stages]
    with ThreadPoolExecutor(max_workers=max(len(stages), 1), thread_name_prefix="asis-stage") as pool:
        running = [pool.submit(stage) for stage in stages]
        try:
            wait(running, return_when=FIRST_EXCEPTION)
            failed = next((future for future in running if future.done() and future.exception() is not None), None)
            if failed is not None:
                progress.cancel()
                wait(running)
                raise failed.exception()  # type: ignore[misc]
        except BaseException:  # Ctrl-C too: the other stages stop at their next progress update
            progress.cancel()
            raise
    return [future.result() for future in running]


def _serial(function: Callable[[T], R], items: Sequence[T], progress: Progress | None, what: str) -> list[R]:
    _tell(progress, what, 0, len(items))
    results = []
    for item in items:
        results.append(function(item))
        _tell(progress, what, len(results), len(items))
    return results


@contextmanager
def connected(cluster: Cluster | Connection | None) -> Iterator[Connection | None]:
    """A connection for a block: none to run in-process, an open one as it is (its owner closes it), or one to
    `cluster` opened now (a local cluster starts once for every stage of the block) and closed at its end."""
    if cluster is None or isinstance(cluster, Connection):
        yield cluster
        return
    with Connection(cluster) as connection:
        yield connection


def _on_cluster(connection: Connection, function: Callable[[T], R], items: Sequence[T], progress: Progress | None,
                what: str, priority: int) -> list[R]:
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    client = connection.client
    # Only the tasks not yet gathered are held: a result taken is released at once, so its worker forgets the task,
    # its inputs and its result then, not when the last task is done (a worker held every task's inputs till then).
    pending = {future.key: future for future in client.map(_on_one_core, [function] * len(items), items, pure=False,
                                                          priority=priority)}
    position = {key: k for k, key in enumerate(pending)}
    results: list[Any] = [None] * len(items)
    stream = as_completed(list(pending.values()))
    try:
        _tell(progress, what, 0, len(items))
        while not stream.is_empty():
            batch = stream.next_batch(block=False)
            if not batch:
                if progress is not None and progress.cancelled:
                    raise Cancelled()
                time.sleep(_POLL_S)
                continue
            for future in batch:
                results[position[future.key]] = future.result()
                pending.pop(future.key).release()
            _tell(progress, what, len(items) - len(pending), len(items))
    except KilledWorker as error:
        raise ClusterError(f"{connection.cluster.name}: {what}: a task's worker died each time it ran it "
                           f"({first_line(error)})") from None
    except ModuleNotFoundError as error:  # a worker without asis (a task's own import error is a bug anyway)
        raise _not_installed(connection, error) from None
    except RuntimeError as error:
        if "deserializ" not in str(error):  # the scheduler's words when it cannot unpickle the tasks
            raise
        raise _not_installed(connection, error) from None
    except CancelledError:
        raise ClusterError(f"{connection.cluster.name}: {what}: the tasks were lost (the scheduler went away or "
                           "cancelled them)") from None
    finally:
        if pending:
            client.cancel(list(pending.values()))
    return results


def _not_installed(connection: Connection, error: BaseException) -> ClusterError:
    cause = error.__cause__ or error  # the scheduler's RuntimeError wraps the import error it met
    return ClusterError(f"{connection.cluster.name}: cannot run asis's tasks ({first_line(cause)}): the "
                        "scheduler and every worker need the same asis installed")


def _tell(progress: Progress | None, what: str, done: int, total: int) -> None:
    if progress is not None:
        progress.update(f"{what}: {done}/{total}", done / max(total, 1))


@contextmanager
def _ctrl_c_held() -> Iterator[None]:
    """Hold Ctrl-C back while a local cluster starts, so that only the caller sees it.

    Ctrl-C reaches the whole process group, and workers interrupted mid-import each print a traceback. The
    threads started meanwhile (Dask's event loop, which spawns the worker processes, restarted ones too) and the
    spawned workers inherit the blocked SIGINT; the caller gets a Ctrl-C pressed during the start-up as soon as
    it is done, and closes the cluster.
    """
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _on_one_core(function: Callable[[T], R], item: T) -> R:
    """`function(item)` run as a worker should run it (`_tune_worker`)."""
    _tune_worker()
    return function(item)


@functools.cache
def _tune_worker() -> None:
    """OpenCV on one thread: a worker is one core's share (the Dask nanny's environment already holds NumPy's
    BLAS to one thread). And glibc's malloc back to keeping freed buffers for reuse: the nanny's
    `MALLOC_TRIM_THRESHOLD_` turns off glibc's adaptive mmap threshold, so that every array over 128 kB is a
    fresh mmap whose pages fault in again; measured here, detection took 1.7× as long (7 × the page faults)."""
    import cv2

    cv2.setNumThreads(1)
    try:
        libc = ctypes.CDLL(None)
        libc.mallopt(_M_MMAP_THRESHOLD, 32 << 20)  # glibc's adaptive threshold's own ceiling on 64-bit
        libc.mallopt(_M_TRIM_THRESHOLD, 64 << 20)
    except (OSError, AttributeError):  # not glibc: its malloc was not tuned either
        pass


@contextmanager
def _environment_kept() -> Iterator[None]:
    """Undo what starting a local cluster writes into this process's environment (the nanny's `OMP_NUM_THREADS=1`
    and others, meant for its workers), which processes this one starts later would inherit."""
    saved = os.environ.copy()
    try:
        yield
    finally:
        for key in set(os.environ) - set(saved):
            del os.environ[key]
        os.environ.update(saved)


def _first_unseen(paths: list[str]) -> str:
    """Run on each worker: the first of `paths` that does not exist there, or "" when it sees them all."""
    return next((p for p in paths if not Path(p).exists()), "")
