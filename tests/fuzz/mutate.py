"""Seeded mutations of a file's bytes, and running one read of the result where nothing can escape.

Generic on purpose: every mutation takes bytes and a `random.Random` and returns bytes, so the scan fuzz
(`scans.py`), the document fuzz (`documents.py`) and `benchmarks/fuzz.py` share them. `run_isolated` runs one
case in a forked child and reports how it ended (result, exception, signal) and its peak memory growth, so a
crash or a runaway allocation in one case shows as that case's outcome instead of ending the run; `run_cases`
and `print_verdicts` are a family runner's loop and output.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import resource
import signal
import struct
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

Mutator = Callable[[bytes, random.Random], bytes]


def truncate(fraction_low: float, fraction_high: float) -> Mutator:
    """Cut the file at a seeded position between two fractions of its length (never keeping all of it)."""

    def cut(data: bytes, rng: random.Random) -> bytes:
        low = int(len(data) * fraction_low)
        high = max(low + 1, min(len(data) - 1, int(len(data) * fraction_high)))
        return data[: rng.randrange(low, high)]

    return cut


def flip(start: int, stop: int | None = None, *, count: int = 1) -> Mutator:
    """XOR `count` seeded bytes in `data[start:stop]` (negative offsets count from the end) with non-zero masks."""

    def flipped(data: bytes, rng: random.Random) -> bytes:
        out = bytearray(data)
        low, high = _span(len(data), start, stop)
        for _ in range(count):
            at = rng.randrange(low, high)
            out[at] ^= rng.randrange(1, 256)
        return bytes(out)

    return flipped


def replace(old: bytes, new: bytes, *, occurrence: int = 0) -> Mutator:
    """Replace the `occurrence`-th `old` by `new` (text headers: counts, field names, keywords)."""

    def replaced(data: bytes, rng: random.Random) -> bytes:
        at = -1
        for _ in range(occurrence + 1):
            at = data.index(old, at + 1)
        return data[:at] + new + data[at + len(old) :]

    return replaced


def pack(offset: int, fmt: str, value: int | float) -> Mutator:
    """Overwrite a binary header field with `struct.pack(fmt, value)` (binary headers: counts, sizes)."""

    def packed(data: bytes, rng: random.Random) -> bytes:
        out = bytearray(data)
        struct.pack_into(fmt, out, offset, value)
        return bytes(out)

    return packed


def splice(offset: int, payload: bytes) -> Mutator:
    """Overwrite bytes at `offset` (negative: from the end) with `payload`, e.g. NaN or inf values."""

    def spliced(data: bytes, rng: random.Random) -> bytes:
        at = offset if offset >= 0 else len(data) + offset
        return data[:at] + payload + data[at + len(payload) :]

    return spliced


def empty() -> Mutator:
    return lambda data, rng: b""


def garbage(size: int) -> Mutator:
    """`size` seeded random bytes in place of the file."""
    return lambda data, rng: rng.randbytes(size)


def prepend(payload: bytes) -> Mutator:
    """`payload` before the file, e.g. a UTF-8 byte-order mark."""
    return lambda data, rng: payload + data


DELETE = object()
"""The value for `json_field` that removes the field instead of setting it."""


def json_field(where: tuple[str | int, ...], value: object) -> Mutator:
    """Set (or with `DELETE` remove) one field of a JSON file, at a path of keys and indices; `()` is the root.

    The file is written back compactly, with NaN and infinity as Python's `json` writes them.
    """

    def lied(data: bytes, rng: random.Random) -> bytes:
        document = json.loads(data)
        if not where:
            return json.dumps(value).encode()
        *parents, last = where
        node = document
        for step in parents:
            node = node[step]
        if value is DELETE:
            del node[last]
        else:
            node[last] = value
        return json.dumps(document).encode()

    return lied


def chain(*mutators: Mutator) -> Mutator:
    """Apply mutators in turn, e.g. a count lie and a truncation."""

    def chained(data: bytes, rng: random.Random) -> bytes:
        for mutator in mutators:
            data = mutator(data, rng)
        return data

    return chained


def mutate(data: bytes, mutator: Mutator, seed: int) -> bytes:
    """The mutated bytes for one seed: the same seed always gives the same file."""
    return mutator(data, random.Random(seed))


def _span(length: int, start: int, stop: int | None) -> tuple[int, int]:
    low = start if start >= 0 else length + start
    high = length if stop is None else (stop if stop >= 0 else length + stop)
    low = max(0, min(low, length - 1))
    return low, max(low + 1, min(high, length))


@dataclass(frozen=True)
class Ended:
    """How one isolated call ended."""

    kind: str
    """"returned", "raised" or "signal"."""
    value: Any = None
    """What the call returned (must pickle), or the exception's type name for "raised"."""
    message: str = ""
    """The exception's text, or the signal's name."""
    growth_mb: float = 0.0
    """Peak resident memory above the child's resident memory when the call began."""
    seconds: float = 0.0


def run_isolated(function: Callable[[], Any], *, timeout_s: float = 60.0,
                 other_growth_mb: Callable[[], float] | None = None) -> Ended:
    """`function()` in a forked child: its result or exception, or the signal that killed it, and its memory.

    `other_growth_mb`, called in the child after `function`, adds memory used elsewhere on its behalf (the
    growth of a `pipeline.contained` child); the larger of the two is reported.
    """
    receiving, sending = os.pipe()
    started = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's code (pytest, the benchmark)
        os.close(receiving)
        _share_forkserver()
        code = 0
        try:
            _answer(sending, function, other_growth_mb)
        except BaseException:  # noqa: BLE001 - the child must always leave through os._exit
            code = 70
        os._exit(code)
    os.close(sending)
    payload = _read_all(receiving, pid, started + timeout_s)
    _, status = os.waitpid(pid, 0)
    seconds = time.monotonic() - started
    if os.WIFSIGNALED(status):
        return Ended("signal", message=signal.Signals(os.WTERMSIG(status)).name, seconds=seconds)
    if not payload:
        return Ended("signal", message=f"exit status {os.WEXITSTATUS(status)} without an answer", seconds=seconds)
    kind, value, message, growth_mb = pickle.loads(payload)
    return Ended(kind, value, message, growth_mb, seconds)


def _share_forkserver() -> None:
    """Let the child use the caller's forkserver (`pipeline.contained`) instead of starting its own.

    multiprocessing checks that its forkserver lives with `waitpid`, which only its parent may call; the server
    is alive (the caller started it), so the check is skipped rather than a new server started for every case.
    """
    from multiprocessing import forkserver

    server = forkserver._forkserver
    if server._forkserver_pid is not None:
        server.ensure_running = lambda: None  # type: ignore[method-assign]


def _answer(channel: int, function: Callable[[], Any], other_growth_mb: Callable[[], float] | None) -> None:
    start_kb = _resident_kb()
    try:
        answer: tuple[Any, ...] = ("returned", function(), "")
    except Exception as error:  # every exception is an outcome the caller classifies
        answer = ("raised", type(error).__name__, str(error))
    growth_mb = max(0, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - start_kb) / 1024
    if other_growth_mb is not None:
        growth_mb = max(growth_mb, other_growth_mb())
    payload = pickle.dumps((*answer, growth_mb))
    with os.fdopen(channel, "wb") as stream:
        stream.write(payload)


def _read_all(channel: int, pid: int, deadline: float) -> bytes:
    import select

    chunks = []
    with os.fdopen(channel, "rb", buffering=0) as stream:
        while True:
            ready, _, _ = select.select([stream], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                os.kill(pid, signal.SIGKILL)
                return b""
            block = stream.read(1 << 16)
            if not block:
                return b"".join(chunks)
            chunks.append(block)


def _resident_kb() -> int:
    with open("/proc/self/statm") as stream:
        return int(stream.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)


# ---------------------------------------------------------------- running a family's cases and reporting them

MEMORY_SLACK_MB = 200.0
"""A case may grow by twice its file's size plus this (the issue's bound for a refused file)."""


@dataclass(frozen=True)
class Verdict:
    """How one case was judged."""

    outcome: str
    """"refused" (one clean error), "read" (a right read) or "wrong" (anything else)."""
    detail: str
    growth_mb: float
    seconds: float


def judged(read: Callable[[], Any], size_mb: float, judge: Callable[[Ended], tuple[str, str]]) -> Verdict:
    """`read()` run isolated and judged: "wrong" if it grew past the bound for `size_mb` of input (its contained
    reader's growth included) or died of a signal, else as `judge` says (outcome, detail)."""
    from pipeline.contained import last_child_growth_mb

    ended = run_isolated(read, other_growth_mb=last_child_growth_mb)
    if ended.growth_mb > 2 * size_mb + MEMORY_SLACK_MB:
        outcome = "wrong", f"memory grew {ended.growth_mb:.0f} MB for {size_mb:.1f} MB of input"
    elif ended.kind == "signal":
        outcome = "wrong", f"died: {ended.message}"
    else:
        outcome = judge(ended)
    return Verdict(*outcome, ended.growth_mb, ended.seconds)


@dataclass(frozen=True)
class FuzzCase:
    """One mutated input of a family: how to make it and what reading it may give."""

    format: str
    """The format or family, e.g. "laz" or "project" (benchmark table rows)."""
    mutation: str
    """The mutation class, e.g. "truncate-body" or "count-2^63" (benchmark table rows)."""
    seed: int
    make: Callable[[Path], Path]
    """Writes the case's file (or directory) under a scratch folder and returns the path to read."""
    must_read: bool = False
    """The mutation keeps the file valid: it must be read, not refused."""

    @property
    def id(self) -> str:
        return f"{self.format}-{self.mutation}-{self.seed}"


C = TypeVar("C", bound=FuzzCase)


def run_cases(cases: Callable[[Path], Iterable[C]], run_case: Callable[[C, Path], Verdict],
              only: set[str] | None = None) -> Iterator[tuple[C, Verdict]]:
    """Every case (or those of `only`) of a family, each in its own scratch folder; the bases in another.

    Meant for a family's fresh process (`python -m tests.fuzz.FAMILY`), whose cases are forked from it.
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="asis-fuzz-") as folder:
        for k, case in enumerate(cases(Path(folder) / "bases")):
            if only is None or case.id in only:
                scratch = Path(folder) / f"case{k}"
                scratch.mkdir()
                yield case, run_case(case, scratch)


def print_verdicts(results: Iterable[tuple[FuzzCase, Verdict]]) -> None:
    """One JSON line per case, as `benchmarks/fuzz.py` and the family's tests read them."""
    for done, verdict in results:
        print(json.dumps({"id": done.id, "format": done.format, "mutation": done.mutation,
                          "outcome": verdict.outcome, "detail": verdict.detail, "growth_mb": verdict.growth_mb,
                          "seconds": verdict.seconds}), flush=True)


def family_verdicts(module: str) -> dict[str, dict[str, Any]]:
    """Every case's verdict by id, from a family's runner (`python -m MODULE`) in a fresh process of its own."""
    import subprocess
    import sys

    root = Path(__file__).parents[2]
    done = subprocess.run([sys.executable, "-m", module], check=False, capture_output=True, text=True,
                          timeout=600, cwd=root, env={**os.environ, "PYTHONPATH": str(root)})
    assert done.returncode == 0, done.stderr[-3000:]
    return {row["id"]: row for row in map(json.loads, done.stdout.splitlines())}


def case_params(cases: Iterable[FuzzCase], known_gaps: dict[str, str]) -> list[Any]:
    """pytest parameters, one per case named by its id; a known gap is a strict xfail (fixing it must remove it)."""
    import pytest

    return [pytest.param(c, id=c.id, marks=[pytest.mark.xfail(reason=known_gaps[c.id], strict=True)]
                         if c.id in known_gaps else []) for c in cases]
