"""Per-wall detection on a Dask cluster gives the serial run's detections; lost workers, unreachable
schedulers, blind workers and Cancel end in one clear error or a retried task, never a hang.

The cluster tests share one local cluster of 2 workers (a cluster costs seconds to start).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import dask
import numpy as np
import psutil
import pytest

from app.cli import main
from pipeline.distributed import Cluster, ClusterError, Connection, run_tasks
from pipeline.errors import AsisError, Cancelled
from pipeline.geometry import WallFrame
from pipeline.io.ply import write_ply
from pipeline.library import Library, load_library
from pipeline.models import DetectParams, OrthoParams, WallParams
from pipeline.progress import Progress
from pipeline.run import detect
from pipeline.survey import project_walls
from pipeline.tiles import TileStore, build_store
from pipeline.wallcache import cache_folder, load_wall_set, save_wall_set
from pipeline.wallimages import WallSet
from tests.app.conftest import tiny_project
from tests.pipeline.synthetic import planted_wall_set


@pytest.fixture(scope="module")
def connection() -> Iterator[Connection]:
    with Connection(Cluster(workers=2)) as opened:
        yield opened
    assert not _worker_processes(), "the local cluster's workers outlived it"


def _worker_processes() -> list[psutil.Process]:
    """Children of this process that are Dask worker processes (spawned by the nanny)."""
    children = psutil.Process().children(recursive=True)
    return [c for c in children if "spawn_main" in " ".join(c.cmdline())]


def _dies_once(marker: Path) -> str:
    """A task that kills its worker the first time it runs (the marker file says it ran)."""
    if not marker.exists():
        marker.touch()
        os._exit(1)
    return marker.name


def _slow(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def _tasks_held(seconds: float) -> int:
    """How many tasks the worker running this one holds (this one included), after `seconds` of work."""
    from distributed import get_worker

    time.sleep(seconds)
    return len(get_worker().state.tasks)


def _fails(wall: str) -> None:
    raise AsisError(f"wall {wall}: cannot be read")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _planted_and_cached(library: Library, folder: Path) -> tuple[WallSet, WallSet]:
    """Three planted walls, and the same walls as a worker reads them back from the wall cache in `folder`."""
    planted = planted_wall_set(3, library, width_m=1.2, height_m=0.8, seed=1)
    save_wall_set(folder, planted, WallParams(), OrthoParams())
    cached = load_wall_set(folder, np.zeros(3))
    assert cached is not None
    return planted, cached


def test_cluster_detection_equals_the_serial_run(connection: Connection, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline import wallcache

    library = load_library()
    planted, cached = _planted_and_cached(library, tmp_path)
    serial = detect(planted, library)
    read_here: list[str] = []
    reader = wallcache._load_image
    monkeypatch.setattr(wallcache, "_load_image", lambda folder, face: read_here.append(face.record.id) or reader(
        folder, face))
    distributed = detect(cached, library, cluster=connection, cache=tmp_path)
    assert read_here == []  # the workers read the walls' images; the caller holds only their records
    assert len(serial.detections) >= 6 and {d.wall for d in serial.detections} == {"W1", "W2", "W3"}
    params, document = DetectParams(), serial.document(DetectParams(), library)
    assert distributed.document(params, library).model_dump_json() == document.model_dump_json()
    assert set(distributed.stage_seconds) == {"depth", "colour", "typing", "consensus"}


def _tile_store_of(planted: WallSet, folder: Path) -> TileStore:
    """A tile store of points on the planted walls' fronts, one in every other pixel, coloured as the pixel."""
    xyz, rgb = [], []
    for image in planted.images:
        rows, columns = np.nonzero(np.indices(image.depth_mm.shape).sum(axis=0) % 2 == 0)
        frame = WallFrame.from_wall(image.record)
        height = image.depth_mm.shape[0]
        u, v = (columns + 0.5) * image.pixel_size_m, (height - rows - 0.5) * image.pixel_size_m
        xyz.append(frame.to_world(u, v, image.depth_mm[rows, columns] / 1000.0))
        rgb.append(image.rgb[rows, columns])
    write_ply(folder / "front.ply", np.concatenate(xyz).astype(np.float32), np.concatenate(rgb))
    return build_store(folder / "tiles", [folder / "front.ply"], offset=np.zeros(3))


def test_cluster_detection_reading_the_raw_points_equals_the_serial_run(connection: Connection,
                                                                        tmp_path: Path) -> None:
    library = load_library()
    planted, cached = _planted_and_cached(library, tmp_path)
    store = _tile_store_of(planted, tmp_path)
    serial = detect(planted, library, tiles=store)
    distributed = detect(cached, library, cluster=connection, cache=tmp_path, tiles=store)
    assert any(d.type.startswith("switch") for d in serial.detections)
    params = DetectParams()
    assert (distributed.document(params, library).model_dump_json()
            == serial.document(params, library).model_dump_json())


def test_detect_command_writes_the_same_file_on_workers(connection: Connection, tmp_path: Path) -> None:
    project = tiny_project(tmp_path)
    planted = planted_wall_set(2, load_library(), width_m=1.2, height_m=0.8, seed=2)
    save_wall_set(cache_folder(project), planted, WallParams(), OrthoParams())
    folder = str(project.folder)
    assert main(["detect", folder, "--out", str(tmp_path / "serial.json")]) == 0
    assert main(["detect", folder, "--out", str(tmp_path / "remote.json"), "--scheduler",
                 connection.address]) == 0
    workers_before = len(_worker_processes())
    assert main(["detect", folder, "--out", str(tmp_path / "local.json"), "--workers", "1"]) == 0
    assert len(_worker_processes()) == workers_before, "the command's own local cluster outlived it"
    serial = (tmp_path / "serial.json").read_bytes()
    assert b'"type": "' in serial
    assert (tmp_path / "remote.json").read_bytes() == serial == (tmp_path / "local.json").read_bytes()


def test_orthoimages_made_on_workers_equal_the_serial_ones(connection: Connection, small_example) -> None:
    """Each face imaged by a task that reads the tile store and writes into the wall cache: same files."""
    serial, _ = project_walls(small_example, force=True)
    folder = cache_folder(small_example)
    written = {path.name: path.read_bytes() for path in sorted(folder.iterdir())}
    assert len(serial.images) >= 4 and any(name.endswith("_depth.npy") for name in written)
    on_workers, reused = project_walls(small_example, force=True, cluster=connection)
    assert not reused and [i.record for i in on_workers.images] == [i.record for i in serial.images]
    assert {path.name: path.read_bytes() for path in sorted(folder.iterdir())} == written


def test_walls_already_cached_need_no_cluster(small_example, capsys: pytest.CaptureFixture[str]) -> None:
    project_walls(small_example)
    nobody = f"tcp://127.0.0.1:{_free_port()}"
    assert main(["walls", str(small_example.folder), "--scheduler", nobody]) == 0
    assert "walls from the cache" in capsys.readouterr().out


def test_a_worker_lost_mid_task_is_retried(connection: Connection, tmp_path: Path) -> None:
    markers = [tmp_path / f"task-{k}" for k in range(3)]
    assert run_tasks(_dies_once, markers, cluster=connection, what="dying") == [m.name for m in markers]


def test_a_task_that_kills_every_worker_it_runs_on_ends_the_run(tmp_path: Path) -> None:
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), Connection(Cluster(workers=1)) as alone:
        with pytest.raises(ClusterError) as caught:
            run_tasks(_dies_once, [tmp_path / "marker"], cluster=alone, what="dying")
    assert str(caught.value).startswith("local cluster of 1 worker: dying: a task's worker died each time it ran")


def test_a_worker_forgets_each_task_once_its_result_is_taken(connection: Connection) -> None:
    """A face's task carries its share of the segmentation; a worker that kept every task's inputs till the
    last was done grew by all of them (5.9 GB for 60 faces of a terrace)."""
    held = run_tasks(_tasks_held, [0.15] * 40, cluster=connection)
    assert max(held[-20:]) <= 6, held  # the 20 or so tasks each worker ran before are gone


def test_a_task_error_reaches_the_caller_as_raised(connection: Connection) -> None:
    with pytest.raises(AsisError) as caught:
        run_tasks(_fails, ["W2"], cluster=connection)
    assert type(caught.value) is AsisError and str(caught.value) == "wall W2: cannot be read"


def test_a_scheduler_nobody_listens_on_is_one_error_within_the_timeout() -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"
    started = time.monotonic()
    with pytest.raises(ClusterError) as caught:
        run_tasks(_slow, [0.0], cluster=Cluster(scheduler=address, timeout_s=1.0))
    assert str(caught.value) == f"scheduler {address}: no answer within 1 s"
    assert time.monotonic() - started < 5


def test_workers_that_cannot_see_the_folder_are_named(connection: Connection, tmp_path: Path) -> None:
    missing = tmp_path / "elsewhere"
    connection.client.wait_for_workers(2, timeout=30)  # a worker killed by another test is back
    with pytest.raises(ClusterError) as caught:
        run_tasks(_slow, [0.0], cluster=connection, reads=[tmp_path, missing])
    workers = ", ".join(sorted(connection.client.scheduler_info()["workers"]))
    assert str(caught.value) == (f"local cluster of 2 workers: workers {workers} cannot see {missing}; the project "
                                 "folder must be at the same path on every worker (a shared file system)")


def test_cancel_stops_the_run(connection: Connection) -> None:
    seen: list[float] = []
    progress = Progress(lambda stage, fraction: seen.append(fraction))
    progress.cancel()
    started = time.monotonic()
    with pytest.raises(Cancelled):
        run_tasks(_slow, [1.0] * 8, cluster=connection, progress=progress)
    assert time.monotonic() - started < 2 and not seen
    assert run_tasks(_slow, [0.0, 0.0], cluster=connection) == [0.0, 0.0], "the cluster runs on after a cancel"


def test_cancel_during_the_run_stops_pending_tasks(connection: Connection) -> None:
    progress = Progress(lambda stage, fraction: progress.cancel() if fraction > 0 else None)
    started = time.monotonic()
    with pytest.raises(Cancelled):
        run_tasks(_slow, [0.5] * 10, cluster=connection, progress=progress)
    assert time.monotonic() - started < 2.0  # two tasks at a time: all ten would take 2.5 s


def test_serial_runs_report_progress_in_order() -> None:
    seen: list[tuple[str, float]] = []
    assert run_tasks(_slow, [0.0, 0.0], cluster=None, progress=Progress(lambda *a: seen.append(a)),
                     what="waiting") == [0.0, 0.0]
    assert seen == [("waiting: 0/2", 0.0), ("waiting: 1/2", 0.5), ("waiting: 2/2", 1.0)]


def test_stages_side_by_side_run_together_and_a_failure_stops_the_others() -> None:
    """Each stage waits for the one after it to have started: one after the other, they could not end."""
    from pipeline.distributed import side_by_side

    started = [threading.Event() for _ in range(3)]

    def stage(k: int):
        def run() -> int:
            started[k].set()
            assert started[(k + 1) % 3].wait(10), "the stages ran one after the other"
            return k
        return run

    assert side_by_side([stage(0), stage(1), stage(2)], together=True, progress=Progress()) == [0, 1, 2]
    assert side_by_side([lambda: 1, lambda: 2], together=False, progress=Progress()) == [1, 2]

    def waiting(progress: Progress) -> None:
        while True:  # a stage's tasks: it reports between them and stops when cancelled
            progress.update("waiting", 0.5)
            time.sleep(0.01)

    def failing() -> None:
        raise AsisError("floors: no floor seen")

    progress = Progress()
    began = time.monotonic()
    with pytest.raises(AsisError, match="no floor seen"):
        side_by_side([lambda: waiting(progress), failing], together=True, progress=progress)
    assert progress.cancelled and time.monotonic() - began < 5


@pytest.mark.parametrize(("options", "message"), [
    (["--workers", "0"], "argument --workers: '0' is not a number of workers ≥ 1"),
    (["--workers", "two"], "argument --workers: 'two' is not a number of workers ≥ 1"),
    (["--workers", "2", "--scheduler", "tcp://h:8786"], "argument --scheduler: not allowed with argument --workers"),
    (["--scheduler", "h:8786"], "argument --scheduler: 'h:8786' is not a scheduler address like tcp://HOST:8786"),
])
def test_cluster_options_are_checked(tmp_path: Path, capsys: pytest.CaptureFixture[str], options: list[str],
                                     message: str) -> None:
    assert main(["detect", str(tmp_path), *options]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"asis: {message} (see `asis detect --help`)"]


def test_scan_files_need_a_project_for_a_remote_cluster(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scan = tiny_project(tmp_path).folder.parent / "a.ply"
    assert main(["detect", str(scan), "--out", str(tmp_path / "d.json"), "--scheduler", "tcp://h:8786"]) == 2
    assert capsys.readouterr().err.strip().startswith("asis: --scheduler needs a PROJECT")


def test_the_review_app_runs_on_the_cluster_it_was_given(connection: Connection, tmp_path: Path) -> None:
    from app.project_session import ProjectSession

    project = tiny_project(tmp_path)
    planted = planted_wall_set(2, load_library(), width_m=1.2, height_m=0.8, seed=3)
    save_wall_set(cache_folder(project), planted, WallParams(), OrthoParams())
    written = {}
    for name, cluster in (("serial", None), ("cluster", Cluster(scheduler=connection.address))):
        seen: list[str] = []
        session = ProjectSession(project, cluster=cluster)
        try:  # a run starts on the Pipeline panel's worker thread
            worker = threading.Thread(target=session.run_pipeline,
                                      args=(DetectParams(), Progress(lambda stage, _: seen.append(stage))))
            worker.start()
            worker.join(60)
        finally:
            session.close()
        written[name] = (project.folder / "detections.json").read_bytes()
        assert "detecting: 2/2" in seen
    assert written["cluster"] == written["serial"] and b'"type": "' in written["serial"]


def test_the_server_takes_the_same_cluster_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", str(tmp_path), "--workers", "1", "--scheduler", "tcp://h:8786"]) == 2
    assert capsys.readouterr().err.strip() == ("asis: argument --scheduler: not allowed with argument --workers "
                                               "(see `asis serve --help`)")
