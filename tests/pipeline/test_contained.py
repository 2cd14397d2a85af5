"""A native crash in a contained call becomes one error; results, errors and progress cross the boundary."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.contained import NativeCrash, last_child_growth_mb, run_contained
from pipeline.errors import Cancelled, ScanError
from pipeline.progress import Progress


def _segfault() -> None:
    os.kill(os.getpid(), signal.SIGSEGV)


def _abort() -> None:
    os.abort()


def _points(count: int) -> np.ndarray:
    return np.arange(count * 3, dtype=np.float32).reshape(count, 3)


def _refuse(path: Path) -> None:
    raise ScanError(path, "header lies")


def _report(steps: int, *, progress: Progress) -> int:
    for step in range(steps):
        progress.update("reading", step / steps)
    return steps


def _slow(*, progress: Progress) -> None:
    for _ in range(600):
        progress.update("waiting", 0.0)
        time.sleep(0.05)


@pytest.mark.parametrize(("crash", "signal_name"), [(_segfault, "SIGSEGV"), (_abort, "SIGABRT")])
def test_a_native_crash_becomes_one_error_naming_the_file_and_signal(crash, signal_name):
    with pytest.raises(NativeCrash) as caught:
        run_contained(crash, path=Path("/scans/bad.laz"), reader="lazrs")
    assert str(caught.value) == f"bad.laz: lazrs crashed reading this file ({signal_name}): the file is corrupt"


def test_arrays_come_back_whole():
    points = run_contained(_points, 100_000, path=Path("a.ply"), reader="test")
    np.testing.assert_array_equal(points, _points(100_000))


def test_the_childs_asis_error_is_raised_as_itself():
    with pytest.raises(ScanError) as caught:
        run_contained(_refuse, Path("/x/b.pcd"), path=Path("b.pcd"), reader="test")
    assert (caught.value.path, caught.value.problem) == (Path("/x/b.pcd"), "header lies")


def test_progress_is_relayed_to_the_caller():
    seen: list[tuple[str, float]] = []
    steps = run_contained(_report, 4, path=Path("c.e57"), reader="test",
                          progress=Progress(lambda stage, fraction: seen.append((stage, fraction))))
    assert steps == 4
    assert seen == [("reading", 0.0), ("reading", 0.25), ("reading", 0.5), ("reading", 0.75)]


def test_cancel_stops_the_child():
    progress = Progress()
    progress.cancel()
    started = time.monotonic()
    with pytest.raises(Cancelled):
        run_contained(_slow, path=Path("d.e57"), reader="test", progress=progress)
    assert time.monotonic() - started < 10


class _Panic(BaseException):
    """What pyo3 raises for a Rust panic: no Exception, so no `except Exception` stops it."""


def _panic() -> None:
    raise _Panic("called `Option::unwrap()` on a `None` value")


def _noisy() -> int:
    print("[Open3D WARNING] Read PCD failed", flush=True)
    os.write(2, b"thread '<unnamed>' panicked\n")
    return 1


def _allocate(megabytes: int) -> int:
    return int(np.ones(megabytes << 17).sum())  # 8-byte floats, every page touched


def test_a_panic_that_is_no_exception_is_a_native_crash():
    with pytest.raises(NativeCrash, match=r"^bad.laz: lazrs crashed reading this file \(_Panic\)"):
        run_contained(_panic, path=Path("bad.laz"), reader="lazrs")


def test_the_childs_own_output_does_not_reach_the_terminal(capfd):
    assert run_contained(_noisy, path=Path("n.pcd"), reader="Open3D") == 1
    assert capfd.readouterr() == ("", "")


def test_the_childs_memory_growth_is_reported():
    run_contained(_allocate, 100, path=Path("m.e57"), reader="test")
    assert 90 <= last_child_growth_mb() <= 150


def test_a_script_without_a_main_guard_is_not_run_again_in_the_child(tmp_path: Path):
    script = tmp_path / "unguarded.py"
    script.write_text("from pathlib import Path\nfrom pipeline.contained import run_contained\n"
                      "print(run_contained(len, 'abc', path=Path('x'), reader='test'))\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=False,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])})
    assert (done.returncode, done.stdout) == (0, "3\n"), done.stderr


class _Unreadable(Exception):
    """Pickles as `(cls, args)` but its `__init__` takes two arguments: unpickling it raises TypeError."""

    def __init__(self, first: str, second: str) -> None:
        super().__init__(f"{first} {second}")


def _raise_unreadable() -> None:
    raise _Unreadable("bad", "header")


def _interrupted() -> str:
    os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C in the terminal reaches the whole process group
    time.sleep(0.1)
    return "went on"


def test_an_exception_that_does_not_unpickle_is_a_native_crash_with_its_cause():
    with pytest.raises(NativeCrash) as caught:
        run_contained(_raise_unreadable, path=Path("/scans/odd.e57"), reader="libE57")
    assert str(caught.value) == ("odd.e57: libE57 crashed reading this file (its answer could not be read back: "
                                 "TypeError): the file is corrupt")


def test_no_memory_for_the_answer_is_a_native_crash(monkeypatch: pytest.MonkeyPatch):
    import multiprocessing.connection

    def no_memory(self: object) -> None:
        raise MemoryError

    monkeypatch.setattr(multiprocessing.connection.Connection, "recv", no_memory)
    with pytest.raises(NativeCrash, match=r"big.ply: test crashed .*\(not enough memory to take its answer\)"):
        run_contained(_points, 10, path=Path("big.ply"), reader="test")


def test_ctrl_c_in_the_child_is_left_to_the_caller():
    assert run_contained(_interrupted, path=Path("a.ply"), reader="test") == "went on"


def test_a_reader_process_that_cannot_start_is_not_blamed_on_the_file(tmp_path: Path) -> None:
    interpreter = tmp_path / "python"
    interpreter.write_text("not executable")  # as when the interpreter is not executable for this user
    script = (
        "import multiprocessing.spawn, sys\n"
        "from pathlib import Path\n"
        "from pipeline import contained\n"
        f"multiprocessing.spawn.set_executable({str(interpreter)!r})\n"
        "try:\n"
        "    contained.run_contained(print, path=Path('base.laz'), reader='lazrs')\n"
        "except contained.ReaderStartError as error:\n"
        "    sys.exit(str(error))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                          cwd=Path(__file__).parents[2], check=False)
    # Python's own resource tracker, failing to start likewise, may warn first (two lines); then ours, one line
    ours = [line for line in done.stderr.splitlines()
            if "resource_tracker" not in line and not line.startswith("  warnings.warn(")]
    assert len(ours) == 1 and ours[0].startswith("cannot start the reader process: "), done.stderr
    assert "base.laz" not in ours[0]
