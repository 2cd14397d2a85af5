"""The journal file under faults and foreign files: each is one JournalError naming the file and the cause,
the journal stays consistent, the state shows nothing that was not stored, and a file that is not ours is
never modified. Faults are made for real: a lock held by another process, a read-only file and disk, a full
tmpfs (mounting needs root; without it those tests skip, and the full-database one still runs)."""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from app.cli import main
from app.review import Review
from app.store import APPLICATION_ID, SCHEMA_VERSION, JournalError, ReviewStore
from pipeline.finishes.review import Correction, FloorCorrection
from tests.app.test_review import WALL, _proposal

ROOT = Path(__file__).resolve().parents[2]
PROPOSALS = [_proposal("d-1", 1.0), _proposal("d-2", 2.0)]
LEGACY_SCHEMA = """
CREATE TABLE IF NOT EXISTS decisions (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    at TEXT NOT NULL,
    reviewer TEXT NOT NULL,
    target TEXT NOT NULL CHECK (target IN ('detection', 'truth')),
    element TEXT NOT NULL,
    action TEXT NOT NULL,
    before TEXT,
    after TEXT,
    undoes INTEGER REFERENCES decisions(seq)
);
"""
"""The schema as asis wrote it before journals were stamped (application_id and user_version 0)."""


def _review(path: Path, **options: float) -> Review:
    return Review(ReviewStore(path, **options), PROPOSALS, [WALL])


def _mount(*arguments: str) -> None:
    result = subprocess.run(["mount", *arguments], check=False, capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f"mount is not permitted here ({result.stderr.strip()})")


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A 1 MB disk of its own, to fill up."""
    folder = tmp_path / "disk"
    folder.mkdir()
    _mount("-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder))
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=True)


def _fill(folder: Path) -> Path:
    """Write a file until the disk is full; returns it (delete it to free the disk)."""
    filler = folder / "filler"
    descriptor = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        while os.write(descriptor, b"\0" * 512):
            pass
    except OSError:
        pass
    finally:
        os.close(descriptor)
    return filler


def _snapshot(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "folder"
            for p in sorted(folder.iterdir())}


def _decide_until_refused(review: Review, limit: int = 5000) -> JournalError:
    """Alternate confirm and reject until the journal refuses; the state must then be as before that try."""
    for k in range(limit):
        before = [d.model_dump() for d in review.elements()]
        try:
            (review.confirm if k % 2 else review.reject)("ana", "d-1")
        except JournalError as error:
            assert [d.model_dump() for d in review.elements()] == before, "a failed write shows as not made"
            return error
    raise AssertionError(f"{limit} decisions stored on a full disk")


def _same_after_replay(review: Review, path: Path) -> None:
    fresh = _review(path)
    assert [d.model_dump() for d in fresh.elements()] == [d.model_dump() for d in review.elements()]
    fresh.store.close()


# faults
@contextmanager
def _locked_by_another_process(path: Path) -> Iterator[None]:
    """Another process holds the journal's write lock (`BEGIN IMMEDIATE`) until the block ends."""
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sqlite3, sys
        db = sqlite3.connect({str(path)!r}, isolation_level=None)
        db.execute("BEGIN IMMEDIATE")
        print("locked", flush=True)
        sys.stdin.read()
    """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
        yield
    finally:
        holder.communicate("")  # the other process ends its transaction


def test_a_journal_locked_by_another_process_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "review.sqlite"
    review = _review(path, timeout_s=0.3)
    with _locked_by_another_process(path):
        start = time.monotonic()
        with pytest.raises(JournalError, match=f"^{path}: decision not stored: locked by another process"):
            review.confirm("ana", "d-1")
        assert time.monotonic() - start >= 0.3, "it waits for the busy timeout first"
        assert review.get("d-1").status == "proposed" and review.store.decisions() == []
    review.confirm("ana", "d-1")
    _same_after_replay(review, path)
    assert review.get("d-1").status == "confirmed"


def test_a_journal_to_set_up_while_another_process_holds_it_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "review.sqlite"
    _sqlite(LEGACY_SCHEMA, wal=True)(path)
    with _locked_by_another_process(path), pytest.raises(
            JournalError, match=f"^{path}: cannot set up the review journal: locked by another process"):
        ReviewStore(path, timeout_s=0.2)
    assert ReviewStore(path).decisions() == [], "set up once the other process is done"


def test_a_full_disk_is_one_clear_error_and_loses_nothing(tmpfs: Path) -> None:
    path = tmpfs / "review.sqlite"
    review = _review(path)
    review.confirm("ana", "d-2")
    filler = _fill(tmpfs)
    error = _decide_until_refused(review)
    assert str(error).startswith(f"{path}: decision not stored: the disk is full")
    _same_after_replay(review, path)
    filler.unlink()
    review.confirm("ana", "d-1")
    assert review.get("d-1").status == "confirmed" and review.get("d-2").status == "confirmed"
    _same_after_replay(review, path)


def test_a_full_database_is_one_clear_error_without_root(tmp_path: Path) -> None:
    """SQLite's own size limit gives the same SQLITE_FULL as a full disk, where mounting is not allowed."""
    path = tmp_path / "review.sqlite"
    review = _review(path)
    pages = review.store._db.execute("PRAGMA page_count").fetchone()[0]
    review.store._db.execute(f"PRAGMA max_page_count = {pages}")
    assert "the disk is full" in str(_decide_until_refused(review))
    _same_after_replay(review, path)


def _as_nobody(code: str) -> str:
    """Run `code` in a process that gives up root after its imports (root writes read-only files)."""
    drop = "os.setgid(65534); os.setuid(65534)" if os.geteuid() == 0 else ""
    script = f"import os, sys\nsys.path.insert(0, {str(ROOT)!r})\n{textwrap.dedent(code)}".replace(
        "# drop root", drop)
    result = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_a_read_only_journal_file_is_one_clear_error() -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "review.sqlite"
        _review(path).confirm("ana", "d-2")
        path.chmod(0o444)
        Path(folder).chmod(0o777)
        outcome = json.loads(_as_nobody(f"""
            import json
            from pathlib import Path
            from app.store import JournalError
            from tests.app.test_store import _review
            # drop root
            review = _review(Path({str(path)!r}))
            try:
                review.confirm("ana", "d-1")
                print(json.dumps(["stored"]))
            except JournalError as error:
                print(json.dumps([str(error), review.get("d-1").status, len(review.store.decisions())]))
        """))
        assert outcome == [f"{path}: decision not stored: the file, its folder or the disk is read-only",
                           "proposed", 1]


def test_a_journal_on_a_read_only_disk_is_one_clear_error(tmp_path: Path) -> None:
    (tmp_path / "rw").mkdir()
    read_only = tmp_path / "ro"
    read_only.mkdir()
    review = _review(tmp_path / "rw" / "review.sqlite")
    review.confirm("ana", "d-1")
    review.store.close()
    _mount("--bind", str(tmp_path / "rw"), str(read_only))
    try:
        _mount("-o", "remount,bind,ro", str(read_only))
        for name in ("review.sqlite", "new.sqlite"):
            with pytest.raises(JournalError, match=f"^{read_only / name}: cannot open the review journal: "
                                                   "the file, its folder or the disk is read-only$"):
                ReviewStore(read_only / name)
    finally:
        subprocess.run(["umount", "-l", str(read_only)], check=True)


# what is at review.sqlite
def _sqlite(statements: str, *, wal: bool = False) -> Callable[[Path], None]:
    def make(path: Path) -> None:
        db = sqlite3.connect(path)
        if wal:
            db.execute("PRAGMA journal_mode=WAL")
        db.executescript(statements)
        db.commit()
        db.close()

    return make


def _bytes(content: bytes) -> Callable[[Path], None]:
    def make(path: Path) -> None:
        path.write_bytes(content)

    return make


def _header_of_a_database(path: Path) -> None:
    _sqlite("CREATE TABLE t (x);")(path)
    path.write_bytes(path.read_bytes()[:60])


FOREIGN = {
    "another program's database": (_sqlite("CREATE TABLE notes (x); INSERT INTO notes VALUES (1);"),
                                   "not a review journal"),
    "another program's database in WAL mode": (_sqlite("CREATE TABLE notes (x);", wal=True),
                                               "not a review journal"),
    "a decisions table of another schema": (_sqlite("CREATE TABLE decisions (seq INTEGER, what TEXT);"),
                                            "not a review journal"),
    "our schema and one table more": (_sqlite(LEGACY_SCHEMA + "CREATE TABLE extra (x);"),
                                      "not a review journal"),
    "a file with another application_id": (_sqlite("PRAGMA application_id = 7; CREATE TABLE t (x);"),
                                           "not a review journal"),
    "an empty database (not ours)": (_sqlite("PRAGMA user_version = 3;"), "not a review journal"),
    "garbage": (_bytes(os.urandom(5000)), "not a review journal \\(not an SQLite file\\)"),
    "a truncated database header": (_header_of_a_database, "not a review journal \\(not an SQLite file\\)"),
    "a journal of a newer asis": (_sqlite(f"PRAGMA application_id = {APPLICATION_ID}; "
                                          "PRAGMA user_version = 99; CREATE TABLE decisions (x);"),
                                  "written by a newer asis \\(journal schema 99"),
}


@pytest.mark.parametrize("case", FOREIGN)
def test_a_file_that_is_not_our_journal_is_refused_untouched(tmp_path: Path, case: str) -> None:
    make, message = FOREIGN[case]
    path = tmp_path / "review.sqlite"
    make(path)
    before = _snapshot(tmp_path)
    with pytest.raises(JournalError, match=f"^{path}: {message}"):
        ReviewStore(path)
    assert _snapshot(tmp_path) == before, "not a byte changed, no -wal or -shm left next to it"


def test_a_folder_at_the_journal_path_is_refused(tmp_path: Path) -> None:
    (tmp_path / "review.sqlite").mkdir()
    with pytest.raises(JournalError, match="review.sqlite: is a folder, not a review journal"):
        ReviewStore(tmp_path / "review.sqlite")


def _legacy_journal_confirming_d1(path: Path, *, wal: bool = False) -> None:
    """A journal as the first schema wrote it (no stamp, no batch column), holding one confirm of d-1."""
    _sqlite(LEGACY_SCHEMA, wal=wal)(path)
    db = sqlite3.connect(path)
    db.execute("INSERT INTO decisions (at, reviewer, target, element, action, before, after) VALUES "
               "('2026-01-01', 'ana', 'detection', 'd-1', 'confirm', NULL, ?)",
               (json.dumps(PROPOSALS[0].model_dump(mode="json") | {"status": "confirmed"}),))
    db.commit()
    db.close()


def test_a_journal_of_the_current_schema_without_a_stamp_opens_and_is_stamped(tmp_path: Path) -> None:
    path = tmp_path / "review.sqlite"
    _legacy_journal_confirming_d1(path, wal=True)
    review = _review(path)
    assert review.get("d-1").status == "confirmed"
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    db.close()
    review.reject("ben", "d-1")
    review.store.close()
    assert _review(path).get("d-1").status == "rejected"


def test_a_new_or_empty_journal_file_is_created_stamped(tmp_path: Path) -> None:
    (tmp_path / "empty.sqlite").touch()  # what an interrupted creation leaves
    for name in ("new.sqlite", "empty.sqlite"):
        _review(tmp_path / name).confirm("ana", "d-1")
        db = sqlite3.connect(tmp_path / name)
        assert db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        db.close()


@pytest.mark.parametrize(("action", "after", "problem"), [
    ("bless", None, "has an unknown action 'bless'"),
    ("confirm", "{not json", "is damaged \\(its element is not JSON\\)"),
])
def test_a_decision_another_program_wrote_is_refused_on_reading(tmp_path: Path, action: str, after: str | None,
                                                                 problem: str) -> None:
    path = tmp_path / "review.sqlite"
    _review(path).store.close()
    db = sqlite3.connect(path)
    db.execute("INSERT INTO decisions (at, reviewer, target, element, action, after) "
               "VALUES ('2026-01-01', 'ana', 'detection', 'd-1', ?, ?)", (action, after))
    db.commit()
    db.close()
    with pytest.raises(JournalError, match=f"review.sqlite: decision 1 {problem}"):
        _review(path)


# the command line
@pytest.fixture
def project(tmp_path: Path) -> Path:
    import numpy as np

    from pipeline.io.ply import write_ply
    from pipeline.models import DetectionsFile
    from pipeline.project import create_project

    write_ply(tmp_path / "s.ply", np.random.default_rng(0).uniform(0, 1, (50, 3)).astype(np.float32))
    folder = create_project(tmp_path / "p", [tmp_path / "s.ply"])[0].folder
    (folder / "detections.json").write_text(DetectionsFile(walls=[WALL], detections=PROPOSALS)
                                            .model_dump_json())
    return folder


def test_export_with_a_folder_as_journal_is_one_line(project: Path, capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    (project / "review.sqlite").mkdir()
    assert main(["export", str(project), "--bcf", str(project.parent / "out.bcf")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith(f"asis: {project / 'review.sqlite'}: ")
    assert "not a review journal" in error
    assert not (project.parent / "out.bcf").exists()


def test_review_export_with_a_journal_of_another_schema_is_one_line(
        project: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _sqlite("CREATE TABLE decisions (seq INTEGER, what TEXT);")(project / "review.sqlite")
    assert main(["review", "export", str(project), "--out", str(project.parent / "r.json")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith(f"asis: {project / 'review.sqlite'}: not a review")


def test_a_fifo_at_the_journal_path_is_refused_without_blocking(tmp_path: Path) -> None:
    """A FIFO has size 0 like an empty file; opening it as a journal would block on it for good."""
    import os
    import threading

    path = tmp_path / "review.sqlite"
    os.mkfifo(path)
    outcome: list[BaseException | None] = []

    def open_it() -> None:
        try:
            ReviewStore(path).close()
            outcome.append(None)
        except BaseException as error:
            outcome.append(error)

    opener = threading.Thread(target=open_it, daemon=True)
    opener.start()
    opener.join(5)
    assert outcome, "opening a FIFO as the journal blocked"
    assert isinstance(outcome[0], JournalError) and "not a regular file" in str(outcome[0])


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_a_read_only_journal_reads_decisions_and_changes_nothing(tmp_path: Path) -> None:
    """Readers (`asis export`, `review export`) must not create, stamp, upgrade or switch a journal to WAL."""
    path = tmp_path / "review.sqlite"
    missing = ReviewStore(path, read_only=True)
    assert missing.decisions() == [] and not path.exists(), "a missing journal is not created"
    missing.close()

    _legacy_journal_confirming_d1(path)  # first schema: no stamp, no batch column
    before = _files(tmp_path)
    review = Review(ReviewStore(path, read_only=True), PROPOSALS, [WALL])
    assert review.get("d-1").status == "confirmed"
    with pytest.raises(JournalError, match="opened read-only"):
        review.reject("ben", "d-1")
    review.store.close()
    assert _files(tmp_path) == before, "the legacy journal is neither stamped nor upgraded"

    path.unlink()
    writer = _review(path)
    writer.confirm("ana", "d-2")
    writer.store.close()
    before = _files(tmp_path)
    reader = ReviewStore(path, read_only=True)
    assert [(d.element, d.action) for d in reader.decisions()] == [("d-2", "confirm")]
    reader.close()
    assert _files(tmp_path) == before


def _schema_1_journal(path: Path) -> None:
    """A journal as schema 1 wrote it (stamped, with batches, no finish corrections), confirming d-1."""
    _legacy_journal_confirming_d1(path)
    db = sqlite3.connect(path)
    db.executescript(f"ALTER TABLE decisions ADD COLUMN batch INTEGER; PRAGMA application_id = {APPLICATION_ID};"
                     "PRAGMA user_version = 1;")
    db.close()


def test_finish_corrections_are_stored_in_order_and_a_schema_1_journal_gains_them(tmp_path: Path) -> None:
    path = tmp_path / "review.sqlite"
    _schema_1_journal(path)
    before = _files(tmp_path)
    reader = ReviewStore(path, read_only=True)
    assert reader.finish_corrections() == [], "a reader of a schema-1 journal sees none"
    reader.close()
    assert _files(tmp_path) == before, "and does not upgrade it"

    store = ReviewStore(path)
    store.record_finish("ana", "W1", Correction(0.5, 1.2, "wood"))
    store.record_finish("ben", "W2", Correction(3.0, 0.4, "tiles"))
    store.record_finish("ana", "W1", Correction(0.6, 1.1, "concrete"))
    store.close()
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
    db.close()
    again = ReviewStore(path, read_only=True)
    assert [(c.reviewer, c.correction) for c in again.finish_corrections("W1")] == [
        ("ana", Correction(0.5, 1.2, "wood")), ("ana", Correction(0.6, 1.1, "concrete"))]
    assert [c.wall for c in again.finish_corrections()] == ["W1", "W2", "W1"]
    assert [d.element for d in again.decisions()] == ["d-1"], "the decisions are kept"
    again.close()


def test_a_damaged_finish_correction_is_one_journal_error(tmp_path: Path) -> None:
    path = tmp_path / "review.sqlite"
    ReviewStore(path).close()
    db = sqlite3.connect(path)
    db.execute("INSERT INTO finish_corrections (at, reviewer, wall, u, v, finish) VALUES "
               "('2026-01-01', 'ana', 'W1', 0.5, 0.5, 'marble')")
    db.commit()
    db.close()
    with pytest.raises(JournalError, match="finish correction 1 is damaged"):
        ReviewStore(path).finish_corrections()


def _schema_2_journal(path: Path) -> None:
    """A journal as schema 2 wrote it (finish corrections, no floor corrections), confirming d-1 and correcting
    a region of W1."""
    _schema_1_journal(path)
    db = sqlite3.connect(path)
    db.executescript("CREATE TABLE finish_corrections (seq INTEGER PRIMARY KEY AUTOINCREMENT, at TEXT NOT NULL,"
                     " reviewer TEXT NOT NULL, wall TEXT NOT NULL, u REAL NOT NULL, v REAL NOT NULL,"
                     " finish TEXT NOT NULL);"
                     "INSERT INTO finish_corrections (at, reviewer, wall, u, v, finish) VALUES "
                     "('2026-01-01T00:00:00.000+00:00', 'ana', 'W1', 0.5, 1.2, 'wood');"
                     "PRAGMA user_version = 2;")
    db.close()


def test_floor_corrections_are_stored_by_storey_and_point_and_a_schema_2_journal_gains_them(tmp_path: Path
                                                                                             ) -> None:
    path = tmp_path / "review.sqlite"
    _schema_2_journal(path)
    before = _files(tmp_path)
    reader = ReviewStore(path, read_only=True)
    assert reader.floor_corrections() == [], "a reader of a schema-2 journal sees none"
    assert [c.correction for c in reader.finish_corrections()] == [Correction(0.5, 1.2, "wood")]
    reader.close()
    assert _files(tmp_path) == before, "and does not upgrade it"

    store = ReviewStore(path)
    first = store.record_floor_finish("ana", FloorCorrection("S1", 512_345.25, 5_401_234.5, "carpet"))
    store.record_floor_finish("ben", FloorCorrection("S2", 3.0, 4.0, "vinyl"))
    store.record_floor_finish("ana", FloorCorrection("S1", 512_346.0, 5_401_235.0, "parquet"))
    store.close()
    assert first.seq == 1 and first.reviewer == "ana"
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
    db.close()
    again = ReviewStore(path, read_only=True)  # reopened: stored the moment each was made
    assert [(c.reviewer, c.correction) for c in again.floor_corrections("S1")] == [
        ("ana", FloorCorrection("S1", 512_345.25, 5_401_234.5, "carpet")),
        ("ana", FloorCorrection("S1", 512_346.0, 5_401_235.0, "parquet"))], "world points kept to the bit"
    assert [c.correction.storey for c in again.floor_corrections()] == ["S1", "S2", "S1"]
    assert [c.correction for c in again.finish_corrections()] == [Correction(0.5, 1.2, "wood")], "walls kept"
    assert [d.element for d in again.decisions()] == ["d-1"], "the decisions are kept"
    again.close()
    fresh = ReviewStore(tmp_path / "new.sqlite", read_only=True)
    assert fresh.floor_corrections() == [], "no journal yet reads as none"
    fresh.close()


@pytest.mark.parametrize("values", ["'S1', 1.0, 2.0, 'plaster'", "'S1', 1e9, 2.0, 'carpet'",
                                    "'S1', 'x', 2.0, 'carpet'"])
def test_a_damaged_floor_correction_is_one_journal_error(tmp_path: Path, values: str) -> None:
    """A wall finish on a floor, a point far off the earth, a coordinate that is not a number."""
    path = tmp_path / "review.sqlite"
    ReviewStore(path).close()
    db = sqlite3.connect(path)
    db.execute(f"INSERT INTO floor_corrections (at, reviewer, storey, x, y, finish) VALUES ('2026-01-01', 'ana', "
               f"{values})")
    db.commit()
    db.close()
    with pytest.raises(JournalError, match="floor finish correction 1 is damaged"):
        ReviewStore(path).floor_corrections()
