"""The review journal: every decision, in SQLite, the moment it is made (who, when, what, before and after).

Each decision is one transaction with `synchronous=FULL` in WAL mode, so once `record` returns, a `kill -9`
of the server (or a power cut) cannot lose it. Nothing is ever updated or deleted: the current state is
derived by replaying the journal, and an undo is a decision of its own.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal

from pipeline.errors import ProjectError

Target = Literal["detection", "truth"]

_SCHEMA = """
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


@dataclass(frozen=True)
class Decision:
    seq: int
    at: str
    reviewer: str
    target: Target
    element: str
    action: str
    before: dict | None
    """The element before the decision (None: it did not exist)."""
    after: dict | None
    """The element after it (None: deleted)."""
    undoes: int | None = None


class ReviewStore:
    """Append-only decisions of one project; safe to share between threads."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as error:
            raise ProjectError(f"{self.path.name}: not a review journal ({error})") from None

    def record(self, reviewer: str, target: Target, element: str, action: str, before: dict | None,
               after: dict | None, undoes: int | None = None) -> Decision:
        """Store one decision durably and return it with its sequence number."""
        return self.record_all(reviewer, target, [(element, action, before, after, undoes)])[0]

    def record_all(self, reviewer: str, target: Target,
                   changes: list[tuple[str, str, dict | None, dict | None, int | None]]) -> list[Decision]:
        """Store (element, action, before, after, undoes) decisions in one transaction: all or none of them
        (loading a truth file replaces every truth object at once)."""
        at = datetime.now(UTC).isoformat(timespec="milliseconds")
        stored = []
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                for element, action, before, after, undoes in changes:
                    cursor = self._db.execute(
                        "INSERT INTO decisions (at, reviewer, target, element, action, before, after, undoes) "
                        "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                        (at, reviewer, target, element, action, _dump(before), _dump(after), undoes))
                    stored.append(Decision(int(cursor.lastrowid), at, reviewer, target, element, action, before,
                                           after, undoes))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return stored

    def decisions(self, after_seq: int = 0) -> list[Decision]:
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, at, reviewer, target, element, action, before, after, undoes FROM decisions "
                "WHERE seq > ? ORDER BY seq", (after_seq,)).fetchall()
        return [Decision(r[0], r[1], r[2], r[3], r[4], r[5], _load(r[6]), _load(r[7]), r[8]) for r in rows]

    def close(self) -> None:
        with self._lock:
            self._db.close()


def _dump(value: dict | None) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True)


def _load(text: str | None) -> dict | None:
    return None if text is None else json.loads(text)
