"""The review journal: every decision, in SQLite, the moment it is made (who, when, what, before and after).

Each decision is one transaction with `synchronous=FULL` in WAL mode, so once `record` returns, a `kill -9`
of the server (or a power cut) cannot lose it. Nothing is ever updated or deleted: the current state is
derived by replaying the journal, and an undo is a decision of its own.

The file is ours only if it says so: a journal is created with `PRAGMA application_id` = "asis" and
`user_version` = its schema version, and any other file at its place is refused without being touched
(checked read-only first, so an unrelated database never gets a WAL or a table). Journals written before the
stamp existed are recognised by their exact schema, given the `batch` column, and stamped; journals of schema 1
are given the table of finish corrections (schema 2), and those of schema 2 the table of floor finish corrections
(schema 3), when first opened for writing. Readers that must
not change the project (`asis export`, `asis review export`) open it with `read_only=True`: never created,
stamped, upgraded or switched to WAL.

Every failure of the file (disk full, locked by another process past the busy timeout, read-only file or
disk, damaged file) becomes one `JournalError` naming the file and the cause; a failed write is rolled back
whole, so the journal holds all of a transaction or none of it.
"""

from __future__ import annotations

import json
import os
import sqlite3
import stat
import threading
from collections.abc import Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, get_args

from pipeline.errors import ProjectError
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES
from pipeline.finishes.review import Correction, FloorCorrection

Target = Literal["detection", "truth"]
Action = Literal["confirm", "reject", "relabel", "move", "resize", "add", "delete", "load", "undo", "redo"]
"""What a decision did; `undo` and `redo` name the decision they take back or re-apply in `undoes`."""
Element = dict[str, Any]
"""A reviewed element as stored: `Detection.model_dump()`."""
Change = tuple[str, Action, Element | None, Element | None, int | None]
"""(element, action, before, after, undoes) of one decision about to be stored."""

APPLICATION_ID = int.from_bytes(b"asis", "big")
"""`PRAGMA application_id` of a review journal (SQLite's way for a file format to name itself)."""
SCHEMA_VERSION = 3
"""`PRAGMA user_version` of the journals this code writes: 1 decisions, 2 also finish corrections, 3 also floor
finish corrections."""
JOURNAL_FILE = "review.sqlite"
"""The journal's name in a project folder."""
DEFAULT_TIMEOUT_S = 5.0
"""How long a write waits for another process's write lock before it gives up."""

_FINISH_TABLE = """CREATE TABLE finish_corrections (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    at TEXT NOT NULL,
    reviewer TEXT NOT NULL,
    wall TEXT NOT NULL,
    u REAL NOT NULL,
    v REAL NOT NULL,
    finish TEXT NOT NULL
)"""
"""A reviewer's "this region is wood": the point clicked (wall metres) and the finish (schema 2)."""
_FLOOR_TABLE = """CREATE TABLE floor_corrections (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    at TEXT NOT NULL,
    reviewer TEXT NOT NULL,
    storey TEXT NOT NULL,
    x REAL NOT NULL,
    y REAL NOT NULL,
    finish TEXT NOT NULL
)"""
"""A reviewer's "this floor region is carpet": the storey, the point clicked (world metres: a floor has no id of
its own, and its image's corner moves when a run finds the storey's extent anew) and the finish (schema 3)."""
_WORLD_LIMIT_M = 1e8
"""World coordinates (projected ones reach 10⁷ m) beyond this are a damaged row."""
_LEGACY_TABLE = """CREATE TABLE decisions (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    at TEXT NOT NULL,
    reviewer TEXT NOT NULL,
    target TEXT NOT NULL CHECK (target IN ('detection', 'truth')),
    element TEXT NOT NULL,
    action TEXT NOT NULL,
    before TEXT,
    after TEXT,
    undoes INTEGER REFERENCES decisions(seq)
)"""
"""The table as the first journals had it (before `batch`); they are recognised by it, then upgraded."""
_BATCH_COLUMN = "batch INTEGER"
_TABLE = _LEGACY_TABLE.removesuffix("\n)") + f",\n    {_BATCH_COLUMN}\n)"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_ACTIONS: frozenset[str] = frozenset(get_args(Action))
_COLUMNS = "seq, at, reviewer, target, element, action, before, after, undoes, batch"


class JournalError(ProjectError):
    """The review journal cannot be opened, read or written; the message names the file and the cause."""


@dataclass(frozen=True)
class Decision:
    seq: int
    """Position in the journal (1, 2, …): replay order, and the number an undo refers to."""
    at: str
    """When it was stored (UTC, ISO 8601, milliseconds)."""
    reviewer: str
    target: Target
    element: str
    action: Action
    before: Element | None
    """The element before the decision (None: it did not exist)."""
    after: Element | None
    """The element after it (None: deleted)."""
    undoes: int | None = None
    """For `undo` and `redo`: the decision taken back or re-applied."""
    batch: int | None = None
    """The first decision of the transaction this one was stored in: one user action (opening a truth file
    replaces every truth object) is one batch, and is undone as one. None in journals from before batches."""


@dataclass(frozen=True)
class FinishCorrection:
    seq: int
    at: str
    reviewer: str
    wall: str
    correction: Correction


@dataclass(frozen=True)
class FloorFinishCorrection:
    seq: int
    at: str
    reviewer: str
    correction: FloorCorrection


class JournalWriter:
    """The journal inside one write transaction (`ReviewStore.transaction`): reads see every decision
    committed before it by any process, and nobody else can write until it ends."""

    def __init__(self, store: ReviewStore, at: str) -> None:
        self._store, self._at = store, at
        self._batch: int | None = None

    def decisions(self, after_seq: int = 0, target: Target | None = None) -> list[Decision]:
        return self._store._select(after_seq, target)

    def next_seq(self) -> int:
        """The sequence number the next `append` gets: unique across processes while the transaction holds,
        so it can name a new element."""
        row = self._store._db.execute("SELECT COALESCE(MAX(seq), 0) + 1 FROM decisions").fetchone()
        return int(row[0])

    def append(self, reviewer: str, target: Target, change: Change) -> Decision:
        element, action, before, after, undoes = change
        if self._batch is None:
            self._batch = self.next_seq()
        cursor = self._store._db.execute(
            f"INSERT INTO decisions ({_COLUMNS.removeprefix('seq, ')}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (self._at, reviewer, target, element, action, _dump(before), _dump(after), undoes, self._batch))
        assert cursor.lastrowid is not None
        return Decision(cursor.lastrowid, self._at, reviewer, target, element, action, before, after, undoes,
                        self._batch)


class ReviewStore:
    """Append-only decisions of one project; safe to share between threads and processes."""

    def __init__(self, path: Path, *, timeout_s: float = DEFAULT_TIMEOUT_S, read_only: bool = False) -> None:
        """`read_only`: for readers; a missing or empty journal reads as no decisions, any write is refused."""
        self.path = Path(path)
        self.timeout_s = timeout_s
        self.read_only = read_only
        self._lock = threading.RLock()
        needs_stamp = _identify(self.path)
        if read_only:
            self._db = _open_read_only(self.path, needs_stamp)
            self._columns = _COLUMNS if _has_batch(self._db) else _COLUMNS.replace("batch", "NULL")
            self._has_finishes = _has_table(self._db, "finish_corrections")
            self._has_floors = _has_table(self._db, "floor_corrections")
            return
        self._has_finishes = self._has_floors = True
        self._columns = _COLUMNS
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None,
                                       timeout=timeout_s)
        except sqlite3.Error as error:
            raise self._open_error(error) from error
        try:
            # read again through SQLite: a creation killed before its end is rolled back on this first read
            if (needs_stamp or _application_id(self._db) != APPLICATION_ID
                    or _user_version(self._db) < SCHEMA_VERSION):
                self._create_or_stamp()
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
        except BaseException as error:
            self._db.close()
            if isinstance(error, sqlite3.Error):
                raise self._open_error(error) from error
            raise

    def record(self, reviewer: str, target: Target, element: str, action: Action, before: Element | None,
               after: Element | None, undoes: int | None = None) -> Decision:
        """Store one decision durably and return it with its sequence number."""
        return self.record_all(reviewer, target, [(element, action, before, after, undoes)])[0]

    def record_all(self, reviewer: str, target: Target, changes: list[Change]) -> list[Decision]:
        """Store (element, action, before, after, undoes) decisions in one transaction: all or none of them
        (loading a truth file replaces every truth object at once)."""
        with self.transaction() as journal:
            return [journal.append(reviewer, target, change) for change in changes]

    def record_finish(self, reviewer: str, wall: str, correction: Correction) -> FinishCorrection:
        """Store one finish correction durably (replayed in order by `finish_corrections`)."""
        with self.transaction("finish correction not stored"):
            cursor = self._db.execute(
                "INSERT INTO finish_corrections (at, reviewer, wall, u, v, finish) VALUES (?, ?, ?, ?, ?, ?)",
                (at := datetime.now(UTC).isoformat(timespec="milliseconds"), reviewer, wall, *correction))
            assert cursor.lastrowid is not None
            return FinishCorrection(cursor.lastrowid, at, reviewer, wall, correction)

    def finish_corrections(self, wall: str | None = None) -> list[FinishCorrection]:
        """The finish corrections (of one wall, if given) in the order made; none in a schema-1 journal read
        read-only (it has no such table, and a reader does not upgrade)."""
        with self._lock:
            try:
                if not self._has_finishes:
                    return []
                rows = self._db.execute(
                    "SELECT seq, at, reviewer, wall, u, v, finish FROM finish_corrections "
                    "WHERE (? IS NULL OR wall = ?) ORDER BY seq", (wall, wall)).fetchall()
            except sqlite3.Error as error:
                raise self._error("cannot read the finish corrections", error) from error
        return [self._finish_correction(row) for row in rows]

    def record_floor_finish(self, reviewer: str, correction: FloorCorrection) -> FloorFinishCorrection:
        """Store one floor finish correction durably (replayed in order by `floor_corrections`)."""
        with self.transaction("floor finish correction not stored"):
            cursor = self._db.execute(
                "INSERT INTO floor_corrections (at, reviewer, storey, x, y, finish) VALUES (?, ?, ?, ?, ?, ?)",
                (at := datetime.now(UTC).isoformat(timespec="milliseconds"), reviewer, *correction))
            assert cursor.lastrowid is not None
            return FloorFinishCorrection(cursor.lastrowid, at, reviewer, correction)

    def floor_corrections(self, storey: str | None = None) -> list[FloorFinishCorrection]:
        """The floor finish corrections (of one storey, if given) in the order made; none in a journal of an
        older schema read read-only."""
        with self._lock:
            try:
                if not self._has_floors:
                    return []
                rows = self._db.execute(
                    "SELECT seq, at, reviewer, storey, x, y, finish FROM floor_corrections "
                    "WHERE (? IS NULL OR storey = ?) ORDER BY seq", (storey, storey)).fetchall()
            except sqlite3.Error as error:
                raise self._error("cannot read the floor finish corrections", error) from error
        return [self._floor_correction(row) for row in rows]

    @contextmanager
    def transaction(self, failure: str = "decision not stored") -> Iterator[JournalWriter]:
        """One write transaction: committed durably when the block ends, rolled back whole if it raises.

        A failure of the file itself raises `JournalError` ("FILE: `failure`: cause"); the block's own
        exceptions pass unchanged.
        """
        if self.read_only:
            raise JournalError(f"{self.path}: {failure}: the journal was opened read-only")
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                yield JournalWriter(self, datetime.now(UTC).isoformat(timespec="milliseconds"))
                self._db.execute("COMMIT")
            except sqlite3.Error as error:
                self._rollback()
                raise self._error(failure, error) from error
            except BaseException:
                self._rollback()
                raise

    def decisions(self, after_seq: int = 0, target: Target | None = None) -> list[Decision]:
        """The decisions after `after_seq` in journal order (of one target, if given)."""
        with self._lock:
            try:
                return self._select(after_seq, target)
            except sqlite3.Error as error:
                raise self._error("cannot read the review journal", error) from error

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def _select(self, after_seq: int, target: Target | None) -> list[Decision]:
        rows = self._db.execute(
            f"SELECT {self._columns} FROM decisions WHERE seq > ? AND (? IS NULL OR target = ?) ORDER BY seq",
            (after_seq, target, target)).fetchall()
        return [self._decision(row) for row in rows]

    def _decision(self, row: tuple[Any, ...]) -> Decision:
        """A stored row, checked: a row another program wrote must not reach the replay as a traceback."""
        if row[5] not in _ACTIONS:
            raise JournalError(f"{self.path}: decision {row[0]} has an unknown action {row[5]!r}")
        try:
            before, after = _load(row[6]), _load(row[7])
        except ValueError:
            raise JournalError(f"{self.path}: decision {row[0]} is damaged (its element is not JSON)") from None
        return Decision(row[0], row[1], row[2], row[3], row[4], row[5], before, after, row[8], row[9])

    def _finish_correction(self, row: tuple[Any, ...]) -> FinishCorrection:
        """A stored correction, checked like a decision (`_decision`)."""
        seq, at, reviewer, wall, u, v, finish = row
        if finish not in FINISHES or not all(isinstance(x, float) and abs(x) < 1e6 for x in (u, v)):
            raise JournalError(f"{self.path}: finish correction {seq} is damaged ({finish!r} at {u!r}, {v!r})")
        return FinishCorrection(seq, at, reviewer, wall, Correction(u, v, finish))

    def _floor_correction(self, row: tuple[Any, ...]) -> FloorFinishCorrection:
        """A stored floor correction, checked like a decision (`_decision`)."""
        seq, at, reviewer, storey, x, y, finish = row
        if (finish not in FLOOR_FINISHES or not isinstance(storey, str)
                or not all(isinstance(c, float) and abs(c) < _WORLD_LIMIT_M for c in (x, y))):
            raise JournalError(f"{self.path}: floor finish correction {seq} is damaged "
                               f"({finish!r} at {x!r}, {y!r} on {storey!r})")
        return FloorFinishCorrection(seq, at, reviewer, FloorCorrection(storey, x, y, finish))

    def _create_or_stamp(self) -> None:
        """Give an empty file our schema, a journal of the first schema its `batch` column and its stamp, or a
        journal of schema 1 or 2 the tables of the schemas after it, in one transaction (decided again inside
        it: another process may have done it meanwhile)."""
        with self.transaction("cannot set up the review journal"):
            if _application_id(self._db) == APPLICATION_ID and _user_version(self._db) >= SCHEMA_VERSION:
                return
            tables = _tables(self._db)
            if tables == set():
                self._db.execute(_TABLE)
            elif tables == _LEGACY_TABLES:
                self._db.execute(f"ALTER TABLE decisions ADD COLUMN {_BATCH_COLUMN}")
            elif _application_id(self._db) != APPLICATION_ID:
                raise JournalError(f"{self.path}: not a review journal (a database of another program); "
                                   "move it away to start a new journal")
            if not _has_table(self._db, "finish_corrections"):
                self._db.execute(_FINISH_TABLE)
            if not _has_table(self._db, "floor_corrections"):
                self._db.execute(_FLOOR_TABLE)
            self._db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            self._db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    def _rollback(self) -> None:
        """Roll back what is left of a failed transaction; SQLite may have rolled it back itself already
        (disk full), and a second rollback must not hide the real cause."""
        if self._db.in_transaction:
            try:
                self._db.execute("ROLLBACK")
            except sqlite3.Error:
                pass

    def _error(self, what: str, error: sqlite3.Error) -> JournalError:
        return JournalError(f"{self.path}: {what}: {_cause(error, self.timeout_s)}")

    def _open_error(self, error: sqlite3.Error) -> JournalError:
        """SQLite says "unable to open" where the folder or disk is read-only (it cannot make the WAL's
        files): name that cause when it is the one."""
        if _writable(self.path):
            return self._error("cannot open the review journal", error)
        return JournalError(f"{self.path}: cannot open the review journal: {_READ_ONLY}")


def _identify(path: Path) -> bool:
    """Refuse anything at `path` that is not a review journal, without modifying it; True if the file must be
    created or stamped (missing, empty, or a journal of the current schema from before the stamp)."""
    if path.is_dir():
        raise JournalError(f"{path}: is a folder, not a review journal; move it away")
    try:
        status = path.stat()
    except FileNotFoundError:
        return True
    except OSError as error:
        raise JournalError(f"{path}: cannot read the review journal ({error.strerror})") from None
    if not stat.S_ISREG(status.st_mode):  # a FIFO or a device: SQLite would block on it, or write into it
        raise JournalError(f"{path}: not a regular file, not a review journal; move it away")
    if status.st_size == 0:
        return True  # an empty file is what an interrupted creation leaves
    try:
        with path.open("rb") as file:
            header = file.read(100)
    except OSError as error:
        raise JournalError(f"{path}: cannot read the review journal ({error.strerror})") from None
    if len(header) < 100 or not header.startswith(_SQLITE_MAGIC):
        raise JournalError(f"{path}: not a review journal (not an SQLite file); move it away to start a "
                           "new journal")
    application_id, version = int.from_bytes(header[68:72], "big"), int.from_bytes(header[60:64], "big")
    if application_id == APPLICATION_ID:
        if version > SCHEMA_VERSION:
            raise JournalError(f"{path}: written by a newer asis (journal schema {version}, this one reads "
                               f"up to {SCHEMA_VERSION})")
        return False
    if application_id != 0 or version != 0 or _read_only_tables(path) != _LEGACY_TABLES:
        raise JournalError(f"{path}: not a review journal (a database of another program); move it away "
                           "to start a new journal")
    return True


def _read_only_uri(path: Path) -> str:
    """`immutable` when the file has no WAL file (so not even a -shm appears next to it), plain read-only when
    it has one, to see the WAL's content too."""
    wal = Path(f"{path}-wal").exists()
    return f"{path.absolute().as_uri()}?{'mode=ro' if wal else 'immutable=1'}"


def _read_only_tables(path: Path) -> set[tuple[str, str]]:
    """The tables of an SQLite file, read without writing anything."""
    try:
        with closing(sqlite3.connect(_read_only_uri(path), uri=True)) as db:
            return _tables(db)
    except sqlite3.Error as error:
        raise JournalError(f"{path}: not a review journal ({error})") from None


def _open_read_only(path: Path, empty: bool) -> sqlite3.Connection:
    """A connection that cannot change `path`: to the file read-only, or (no journal yet: missing, empty) to an
    empty journal in memory, the file left as it is."""
    try:
        if empty and (not path.exists() or path.stat().st_size == 0):
            db = sqlite3.connect(":memory:", check_same_thread=False)
            db.execute(_TABLE)
            db.execute(_FINISH_TABLE)
            db.execute(_FLOOR_TABLE)
            return db
        return sqlite3.connect(_read_only_uri(path), uri=True, check_same_thread=False, isolation_level=None)
    except sqlite3.Error as error:
        raise JournalError(f"{path}: cannot read the review journal: {error}") from None


def _has_batch(db: sqlite3.Connection) -> bool:
    """Whether the journal has the `batch` column (journals of the first schema, read only, do not)."""
    try:
        return any(row[1] == "batch" for row in db.execute("PRAGMA table_info(decisions)"))
    except sqlite3.Error:
        return False


def _tables(db: sqlite3.Connection) -> set[tuple[str, str]]:
    rows = db.execute("SELECT name, sql FROM sqlite_master").fetchall()
    return {(name, " ".join((sql or "").split())) for name, sql in rows}


def _application_id(db: sqlite3.Connection) -> int:
    return int(db.execute("PRAGMA application_id").fetchone()[0])


def _user_version(db: sqlite3.Connection) -> int:
    return int(db.execute("PRAGMA user_version").fetchone()[0])


def _has_table(db: sqlite3.Connection, name: str) -> bool:
    try:
        row = db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (name,)).fetchone()
    except sqlite3.Error:
        return False
    return row is not None


def _schema_tables() -> set[tuple[str, str]]:
    with closing(sqlite3.connect(":memory:")) as db:
        db.execute(_LEGACY_TABLE)
        return _tables(db)


_LEGACY_TABLES = _schema_tables()
"""What a journal of this schema holds: `decisions` and SQLite's `sqlite_sequence` (its AUTOINCREMENT)."""


_READ_ONLY = "the file, its folder or the disk is read-only"
_CAUSES = {
    sqlite3.SQLITE_FULL: "the disk is full",
    sqlite3.SQLITE_BUSY: "locked by another process (still busy after {timeout_s:g} s); try again",
    sqlite3.SQLITE_LOCKED: "locked by another process (still busy after {timeout_s:g} s); try again",
    sqlite3.SQLITE_READONLY: _READ_ONLY,
    sqlite3.SQLITE_CANTOPEN: "cannot open the file (missing folder or no permission)",
    sqlite3.SQLITE_PERM: "no permission to write the file",
    sqlite3.SQLITE_NOTADB: "the file is damaged ({error})",
    sqlite3.SQLITE_CORRUPT: "the file is damaged ({error})",
    sqlite3.SQLITE_IOERR: "disk I/O error ({error})",
}
"""SQLite's primary result codes in words a user can act on."""


def _cause(error: sqlite3.Error, timeout_s: float) -> str:
    code = getattr(error, "sqlite_errorcode", 0) & 0xFF
    return _CAUSES.get(code, "{error}").format(timeout_s=timeout_s, error=error)


def _writable(path: Path) -> bool:
    """Whether the journal's file and folder can be written (`access` sees read-only disks even for root)."""
    folder_ok = os.access(path.parent, os.W_OK)
    return folder_ok and (not path.exists() or os.access(path, os.W_OK))


def _dump(value: Element | None) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True)


def _load(text: str | None) -> Element | None:
    return None if text is None else json.loads(text)
