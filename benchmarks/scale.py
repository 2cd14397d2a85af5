"""Scale (issue 11): `asis detect` on a generated terrace of houses, in a fresh process, timed, with the peak
memory of its whole process tree (the CLI and any Dask workers it starts); and 1 against 2 workers on one building.

Targets: peak memory per worker ≤ 2 GB whatever the project's size, shown on ≥ 200 M points (`ASIS_BENCH_SCALE=1`
adds a terrace of `BIG_HOUSES` houses, ~210 M points and ~10 GB of scans and cache, generated under `BIG_FOLDER`
since it is never committed); on the building, 2 workers ≥ 1.7× faster than 1.

Each detect run starts without the project's wall cache, so the walls and orthoimages are computed as on a first run.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from pipeline.project import is_project, open_project

WORKER_TARGET_MB = 2048.0
SPEED_UP_TARGET = 1.7
STEP_DEG = 0.3
"""The building's default resolution: ~19 M points a house."""
HOUSES = 2
BIG_HOUSES = 11
BIG_FOLDER = Path("/tmp/asis-bench-scale")
TIMEOUT_S = 4 * 3600.0
"""For one detect run; a run past it is killed and reported as such."""
POLL_S = 0.2
HEADROOM_MB = 3072.0
"""Left to the rest of the machine when a run's memory is limited by default."""


@dataclass(frozen=True)
class TreeRun:
    """One command's run: how long, how it ended, and the memory of each process of its tree."""

    seconds: float
    exit_code: int | None
    """None: killed (see `killed`)."""
    killed: str
    """Why the tree was killed ("" when it ran to its end)."""
    peak_mb: dict[int, tuple[str, float]]
    """Per process id: its command line (shortened) and its peak resident memory (VmHWM, MB)."""
    total_peak_mb: float
    """The largest sum of the tree's resident memory seen at one poll."""
    kernel_peak_mb: float
    """The kernel's figure for the main process (ru_maxrss: its peak, or a reaped descendant's if larger)."""
    log: Path


def measure_tree(command: list[str], *, log: Path, timeout_s: float = TIMEOUT_S,
                 limit_mb: float | None = None) -> TreeRun:
    """Run `command` (a full executable path first) in its own session, its output in `log`, reading every process
    of its tree from /proc each `POLL_S` (a child's VmHWM is its exact peak up to the last poll before it exits).
    The tree is killed past `timeout_s`, or once its resident memory passes `limit_mb` (default: what the machine
    has available at the start, less `HEADROOM_MB`, so a run that outgrows the machine fails alone)."""
    limit_mb = _available_mb() - HEADROOM_MB if limit_mb is None else limit_mb
    log.parent.mkdir(parents=True, exist_ok=True)
    actions = [(os.POSIX_SPAWN_OPEN, 1, str(log), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644),
               (os.POSIX_SPAWN_DUP2, 1, 2)]
    started = time.perf_counter()
    pid = os.posix_spawn(command[0], command, os.environ, file_actions=actions, setsid=True)
    peaks: dict[int, tuple[str, float]] = {}
    total = 0.0
    killed = ""
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.perf_counter() - started > timeout_s:
            killed = f"at the {timeout_s:.0f} s timeout"
        elif total > limit_mb:
            killed = f"at {total:.0f} MB resident, past the {limit_mb:.0f} MB limit"
        if killed:
            os.killpg(pid, signal.SIGKILL)  # the session's group: the CLI and every worker it started
            _, status, usage = os.wait4(pid, 0)
            break
        now = 0.0
        for member in [pid, *_descendants(pid)]:
            if (memory := _memory_mb(member)) is None:
                continue
            rss, hwm = memory
            now += rss
            label = peaks[member][0] if member in peaks else _command_line(member)
            peaks[member] = (label, max(hwm, peaks.get(member, ("", 0.0))[1]))
        total = max(total, now)
        time.sleep(POLL_S)
    seconds = time.perf_counter() - started
    return TreeRun(seconds, None if killed else os.waitstatus_to_exitcode(status), killed, peaks, total,
                   usage.ru_maxrss / 1024, log)


def _available_mb() -> float:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("/proc/meminfo: no MemAvailable")


def _descendants(root: int) -> list[int]:
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # exited meanwhile
        parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = [], [root]
    while frontier:
        children = [p for p, parent in parents.items() if parent in frontier]
        found += children
        frontier = children
    return found


def _memory_mb(pid: int) -> tuple[float, float] | None:
    """(VmRSS, VmHWM) of `pid` in MB, or None once it has exited."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return None
    values = {k: int(v.split()[0]) / 1024 for k, _, v in (line.partition(":") for line in lines)
              if k in ("VmRSS", "VmHWM")}
    return (values["VmRSS"], values["VmHWM"]) if len(values) == 2 else None


def _command_line(pid: int) -> str:
    try:
        words = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    return " ".join(Path(w.decode(errors="replace")).name if k == 0 else w.decode(errors="replace")
                    for k, w in enumerate(words) if w)[:70]


def terrace(folder: Path, houses: int, *, step_deg: float = STEP_DEG) -> Path:
    """The terrace's project in `folder`, generated (in a fresh process, timed and measured) unless already there."""
    if is_project(folder):
        return folder
    shutil.rmtree(folder, ignore_errors=True)
    done = subprocess.run([sys.executable, "-m", "benchmarks.terrace_one", str(folder), str(houses), str(step_deg)],
                          capture_output=True, text=True, check=True)
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"generated {houses} houses at {step_deg:g}°: {figures['points']:,} points, {figures['stations']} scans; "
          f"scanning {figures['scan_seconds']:.0f} s at peak {figures['scan_peak_mb']:.0f} MB, then creating the "
          f"project {figures['seconds'] - figures['scan_seconds']:.0f} s at peak {figures['peak_mb']:.0f} MB")
    return folder


def has_workers() -> bool:
    """Whether the CLI in use offers `asis detect --workers N`."""
    done = subprocess.run([sys.executable, "-m", "app.cli", "detect", "--help"], capture_output=True, text=True,
                          check=True)
    return "--workers" in done.stdout


def detect_run(project: Path, *, workers: int | None, timeout_s: float = TIMEOUT_S) -> tuple[TreeRun, Path]:
    """`asis detect PROJECT` (with `--workers N` when given) from a cold wall cache, in a fresh process; the run
    and the detections file it writes."""
    shutil.rmtree(project / "cache" / "walls", ignore_errors=True)
    label = "serial" if workers is None else f"workers-{workers}"
    out = project / f"bench-{label}.json"
    command = [sys.executable, "-m", "app.cli", "detect", str(project), "--out", str(out)]
    if workers is not None:
        command += ["--workers", str(workers)]
    return measure_tree(command, log=project / f"bench-{label}.log", timeout_s=timeout_s), out


def report(project: Path, measured: tuple[TreeRun, Path], what: str) -> None:
    """Points, walls, detections, seconds, and peak memory per process and in total against the target."""
    run, out = measured
    record = open_project(project).record
    points = sum(s.points for s in record.scans)
    print(f"\n== scale: asis detect on {what}: {points:,} points, {len(record.scans)} scans ==")
    if run.exit_code != 0:
        ending = f"killed {run.killed}" if run.killed else f"exit code {run.exit_code}"
        tail = run.log.read_text(errors="replace").strip().splitlines()[-3:]
        print(f"FAILED after {run.seconds:.0f} s ({ending}); log {run.log}: " + " | ".join(tail))
    else:
        document = json.loads(out.read_text())
        print(f"{len(document['walls'])} walls, {len(document['detections'])} detections, {run.seconds:.1f} s "
              f"({points / run.seconds / 1e6:.2f} M points/s)")
    print(f"{'pid':>8} {'peak MB':>9} {'/ 2 GB':>7}  process")
    for pid, (command, peak) in sorted(run.peak_mb.items(), key=lambda item: -item[1][1]):
        if peak >= 50:  # leave out helpers (a resource tracker) that hold next to nothing
            print(f"{pid:>8} {peak:9.0f} {peak / WORKER_TARGET_MB:6.2f}×  {command}")
    worst = max((peak for _, peak in run.peak_mb.values()), default=0.0)
    verdict = "met" if worst <= WORKER_TARGET_MB else "NOT met"
    print(f"largest process {worst:.0f} MB = {worst / WORKER_TARGET_MB:.2f}× the 2 GB per worker (target ≤ 1: "
          f"{verdict}); tree total {run.total_peak_mb:.0f} MB (sampled every {POLL_S:g} s), kernel's peak of the "
          f"main process {run.kernel_peak_mb:.0f} MB")


def run(out: Path, *, houses: int = HOUSES) -> None:
    """The default benchmark: a terrace of `houses` in `out`, serial and (when the CLI has them) on 2 workers."""
    project = terrace(out / f"terrace-{houses}", houses)
    workers = has_workers()
    report(project, detect_run(project, workers=None), f"a terrace of {houses} houses, serial")
    if workers:
        report(project, detect_run(project, workers=2), f"a terrace of {houses} houses, 2 workers")


def run_big() -> None:
    """The ≥ 200 M-point terrace, only with `ASIS_BENCH_SCALE=1` (an hour or more); needs ~12 GB free in /tmp."""
    if os.environ.get("ASIS_BENCH_SCALE") != "1":
        print(f"\n(scale at ≥ 200 M points skipped: set ASIS_BENCH_SCALE=1 for a terrace of {BIG_HOUSES} houses "
              f"in {BIG_FOLDER})")
        return
    free_gb = shutil.disk_usage(BIG_FOLDER.parent).free / 2**30
    if free_gb < 12 and not is_project(BIG_FOLDER / f"terrace-{BIG_HOUSES}"):
        print(f"\n(scale at ≥ 200 M points skipped: {free_gb:.0f} GB free in {BIG_FOLDER.parent}, 12 GB needed)")
        return
    run(BIG_FOLDER, houses=BIG_HOUSES)


def speed_up(out: Path) -> None:
    """1 against 2 workers on one building (the terrace's first house, the building of seed 0)."""
    if not has_workers():
        print("\n(workers speed-up skipped: this `asis detect` has no --workers)")
        return
    project = terrace(out / "terrace-1", 1)
    one, two = detect_run(project, workers=1)[0], detect_run(project, workers=2)[0]
    if one.exit_code != 0 or two.exit_code != 0:
        print(f"\n== workers speed-up: FAILED (exit codes {one.exit_code}, {two.exit_code}; logs {one.log}, "
              f"{two.log}) ==")
        return
    ratio = one.seconds / two.seconds
    print(f"\n== workers speed-up on one building: 1 worker {one.seconds:.1f} s, 2 workers {two.seconds:.1f} s: "
          f"{ratio:.2f}× (target ≥ {SPEED_UP_TARGET}×: {'met' if ratio >= SPEED_UP_TARGET else 'NOT met'}) ==")


if __name__ == "__main__":
    bench_out = Path("bench-out")
    run(bench_out)
    speed_up(bench_out)
    run_big()
