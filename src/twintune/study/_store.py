"""Studies that survive: every evaluation stored, runs that resume, nothing lost.

A store is an SQLite database (Python's ``sqlite3``, WAL mode, so that readers never wait for
the writer) selected by URL: ``sqlite:///path/to/file.db``, or ``sqlite:///:memory:`` for an
in-memory store. It holds studies (by name); a study holds runs (one method with one seed);
a run holds

- every evaluation: iteration, index in the batch, the gains, the cost, every metric,
  aborted or not, and the time it was committed;
- per iteration, a checkpoint: the evaluations so far and the optimizer's full state
  (population, leaders, random generator state) where the method exposes it;
- its settings and, once finished, its result (finished runs are never written again).

A study records its provenance: the whole configuration (TOML), the package version, the
seeds, the executor, the start and the end.

Resuming replays a run from its seed: every batch the optimizer asks for again is answered
from the store instead of being evaluated (committed evaluations are never repeated), and the
replayed optimizer state is checked against each checkpoint. Optimizers are deterministic
for a seed and their costs, so the resumed run is the uninterrupted run, bit for bit, for
every method, including those whose state lives inside a wrapped library.

Every batch is committed in one transaction together with its checkpoint: a run killed at
any moment loses at most the batch in flight. Names are data, always bound as parameters.
Opening a file that is not a twintune store, was written by a newer schema, is locked by
another writer or is corrupted raises ``StoreError`` and leaves the file untouched.
"""

from __future__ import annotations

import datetime as _dt
import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..twin import GAIN_NAMES

__all__ = ["Store", "StoreError", "RunRecord", "StudyRecord", "SCHEMA_VERSION", "METRIC_COLUMNS"]

SCHEMA_VERSION = 1
APPLICATION = "twintune"
METRIC_COLUMNS = (
    "max_error",
    "itae",
    "iae",
    "ise",
    "rms_error",
    "iau",
    "max_current",
    "saturation",
    "aborted",
    "duration",
)
_SQLITE_HEADER = b"SQLite format 3\x00"

_SCHEMA = f"""
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE studies (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, state TEXT NOT NULL,
    started TEXT NOT NULL, ended TEXT, provenance TEXT NOT NULL);
CREATE TABLE runs (
    id INTEGER PRIMARY KEY, study_id INTEGER NOT NULL REFERENCES studies(id),
    method TEXT NOT NULL, seed INTEGER, state TEXT NOT NULL, settings TEXT NOT NULL,
    started TEXT NOT NULL, ended TEXT, result TEXT, UNIQUE (study_id, method, seed));
CREATE TABLE evaluations (
    run_id INTEGER NOT NULL REFERENCES runs(id), iteration INTEGER NOT NULL,
    idx INTEGER NOT NULL, {", ".join(f"{g} REAL NOT NULL" for g in GAIN_NAMES)},
    cost REAL NOT NULL, {", ".join(f"{m} REAL" for m in METRIC_COLUMNS)},
    time TEXT NOT NULL, PRIMARY KEY (run_id, iteration, idx));
CREATE TABLE checkpoints (
    run_id INTEGER NOT NULL REFERENCES runs(id), iteration INTEGER NOT NULL,
    nfev INTEGER NOT NULL, state TEXT, time TEXT NOT NULL, PRIMARY KEY (run_id, iteration));
"""


class StoreError(ValueError):
    """A store that cannot be used as asked; the message says which and why."""


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class StudyRecord:
    id: int
    name: str
    state: str
    started: str
    ended: str | None
    provenance: dict[str, Any]


@dataclass(frozen=True)
class RunRecord:
    id: int
    study_id: int
    method: str
    seed: int | None
    state: str
    settings: dict[str, Any]
    started: str
    ended: str | None
    result: dict[str, Any] | None


def _parse_url(url: str) -> str:
    prefix = "sqlite:///"
    if not isinstance(url, str) or not url.startswith(prefix):
        raise StoreError(
            f"store must be a URL like sqlite:///path/to/study.db or "
            f"sqlite:///:memory:, got {url!r}"
        )
    path = url[len(prefix) :]
    if not path:
        raise StoreError(f"store URL {url!r} names no file")
    return path


class Store:
    """A study store; ``Store(url)`` opens (or creates) it. Use as a context manager."""

    def __init__(self, url: str, *, readonly: bool = False, timeout: float = 5.0) -> None:
        self.url = url
        self.readonly = readonly
        path = _parse_url(url)
        self.path = None if path == ":memory:" else Path(path)
        if self.path is None:
            if readonly:
                raise StoreError("an in-memory store cannot be opened read-only")
            self._con = sqlite3.connect(":memory:", isolation_level=None)
            self._create()
            return
        exists = self.path.exists() and self.path.stat().st_size > 0
        if not exists:
            if readonly:
                raise StoreError(f"store {str(self.path)!r} does not exist")
            if not self.path.parent.is_dir():
                raise StoreError(
                    f"cannot create store {str(self.path)!r}: the folder "
                    f"{str(self.path.parent)!r} does not exist"
                )
        else:
            self._check_existing(timeout)  # read-only: a bad file is never touched
        mode = "ro" if readonly else "rwc"
        try:
            self._con = sqlite3.connect(
                f"file:{self.path}?mode={mode}", uri=True, timeout=timeout, isolation_level=None
            )
            self._con.execute("PRAGMA foreign_keys = ON")
            if readonly:
                return
            self._lock_probe()
            if not exists:
                self._con.execute("PRAGMA journal_mode = WAL")
                self._create()
            self._con.execute("PRAGMA synchronous = NORMAL")
        except sqlite3.OperationalError as exc:
            self._close_quietly()
            if "locked" in str(exc) or "busy" in str(exc):
                raise StoreError(self._locked_message()) from None
            raise StoreError(f"cannot open store {str(self.path)!r}: {exc}") from None

    # --- opening ---------------------------------------------------------------------------
    def _locked_message(self) -> str:
        return (
            f"store {str(self.path)!r} is locked by another writer; wait until that run "
            "ends, or use another store (reading it with `twintune studies` works)"
        )

    def _check_existing(self, timeout: float) -> None:
        assert self.path is not None
        try:
            with self.path.open("rb") as fh:
                head = fh.read(16)
        except OSError as exc:
            raise StoreError(f"cannot read store {str(self.path)!r}: {exc}") from None
        if head != _SQLITE_HEADER:
            raise StoreError(
                f"{str(self.path)!r} is not a twintune store (not an SQLite "
                "database); choose another file"
            )
        try:
            con = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=timeout)
            try:
                tables = {
                    r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                }
                if "meta" not in tables:
                    raise StoreError(
                        f"{str(self.path)!r} is an SQLite database but not a "
                        "twintune store; choose another file"
                    )
                meta = dict(con.execute("SELECT key, value FROM meta"))
                con.execute("PRAGMA quick_check").fetchall()
            finally:
                con.close()
        except sqlite3.OperationalError as exc:
            if "locked" in str(exc) or "busy" in str(exc):
                raise StoreError(self._locked_message()) from None
            raise StoreError(f"store {str(self.path)!r} cannot be read: {exc}") from None
        except sqlite3.DatabaseError as exc:
            raise StoreError(
                f"store {str(self.path)!r} is corrupted ({exc}); it was left as it is"
            ) from None
        if meta.get("application") != APPLICATION:
            raise StoreError(
                f"{str(self.path)!r} is an SQLite database but not a twintune "
                "store; choose another file"
            )
        try:
            version = int(meta.get("schema_version", "0"))
        except ValueError:
            version = -1
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"store {str(self.path)!r} was written by a newer twintune "
                f"(schema {version}; this version reads up to {SCHEMA_VERSION}); "
                "upgrade twintune to use it"
            )
        if version < 1:
            raise StoreError(
                f"store {str(self.path)!r} has an unknown schema version "
                f"{meta.get('schema_version')!r}"
            )

    def _lock_probe(self) -> None:
        """Take the write lock for a moment: another writer means a clear error now."""
        self._con.execute("BEGIN IMMEDIATE")
        self._con.execute("ROLLBACK")

    def _create(self) -> None:
        # the schema and its meta rows in one transaction: a store is complete or absent
        meta = (
            f"INSERT INTO meta VALUES ('application', '{APPLICATION}');"
            f"INSERT INTO meta VALUES ('schema_version', '{SCHEMA_VERSION}');"
            f"INSERT INTO meta VALUES ('created', '{_now()}');"
        )
        self._con.executescript("BEGIN IMMEDIATE;" + _SCHEMA + meta + "COMMIT;")

    def _close_quietly(self) -> None:
        try:
            self._con.close()
        except Exception:  # noqa: BLE001 - closing a half-opened connection
            pass

    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- transactions ----------------------------------------------------------------------
    def _tx(self):
        store = self

        class _Tx:
            def __enter__(self):
                if store.readonly:
                    raise StoreError("this store was opened read-only")
                try:
                    store._con.execute("BEGIN IMMEDIATE")
                except sqlite3.OperationalError as exc:
                    if "locked" in str(exc) or "busy" in str(exc):
                        raise StoreError(store._locked_message()) from None
                    raise
                return store._con

            def __exit__(self, et, ev, tb):
                if et is None:
                    store._con.execute("COMMIT")
                else:
                    store._con.execute("ROLLBACK")
                return False

        return _Tx()

    # --- studies ---------------------------------------------------------------------------
    def studies(self) -> list[StudyRecord]:
        rows = self._con.execute(
            "SELECT id, name, state, started, ended, provenance FROM studies ORDER BY id"
        ).fetchall()
        return [StudyRecord(r[0], r[1], r[2], r[3], r[4], json.loads(r[5])) for r in rows]

    def study(self, name: str) -> StudyRecord | None:
        r = self._con.execute(
            "SELECT id, name, state, started, ended, provenance FROM studies WHERE name = ?",
            (name,),
        ).fetchone()
        return None if r is None else StudyRecord(r[0], r[1], r[2], r[3], r[4], json.loads(r[5]))

    def create_study(self, name: str, provenance: dict[str, Any]) -> StudyRecord:
        if not isinstance(name, str) or not name.strip():
            raise StoreError(f"a study needs a name, got {name!r}")
        if self.study(name) is not None:
            raise StoreError(
                f"study {name!r} already exists in {self.url}; use --resume to "
                "continue it, or another --study name"
            )
        with self._tx() as con:
            con.execute(
                "INSERT INTO studies (name, state, started, provenance) VALUES "
                "(?, 'running', ?, ?)",
                (name, _now(), json.dumps(provenance)),
            )
        study = self.study(name)
        assert study is not None
        return study

    def set_study_state(self, study_id: int, state: str) -> None:
        with self._tx() as con:
            ended = _now() if state in ("finished", "interrupted") else None
            con.execute(
                "UPDATE studies SET state = ?, ended = ? WHERE id = ?", (state, ended, study_id)
            )

    # --- runs ------------------------------------------------------------------------------
    def runs(self, study_id: int) -> list[RunRecord]:
        rows = self._con.execute(
            "SELECT id, study_id, method, seed, state, settings, started, "
            "ended, result FROM runs WHERE study_id = ? ORDER BY id",
            (study_id,),
        ).fetchall()
        return [self._run(r) for r in rows]

    @staticmethod
    def _run(r: tuple) -> RunRecord:
        return RunRecord(
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            json.loads(r[5]),
            r[6],
            r[7],
            None if r[8] is None else json.loads(r[8]),
        )

    def run(
        self, study_id: int, method: str, seed: int | None, settings: dict[str, Any]
    ) -> RunRecord:
        """The run of ``method`` with ``seed`` in the study, created if it is new.

        An existing run must have the same settings: resuming with other settings would not
        continue the same run.
        """
        r = self._con.execute(
            "SELECT id, study_id, method, seed, state, settings, started, "
            "ended, result FROM runs WHERE study_id = ? AND method = ? AND "
            "seed IS ?",
            (study_id, method, seed),
        ).fetchone()
        if r is not None:
            rec = self._run(r)
            if rec.settings != json.loads(json.dumps(settings)):
                diff = sorted(
                    k
                    for k in set(rec.settings) | set(settings)
                    if rec.settings.get(k) != json.loads(json.dumps(settings)).get(k)
                )
                raise StoreError(
                    f"the stored run {method} seed {seed} has other settings "
                    f"({', '.join(diff)}); resume it with the stored settings "
                    "or start another study"
                )
            return rec
        with self._tx() as con:
            con.execute(
                "INSERT INTO runs (study_id, method, seed, state, settings, started) "
                "VALUES (?, ?, ?, 'running', ?, ?)",
                (study_id, method, seed, json.dumps(settings), _now()),
            )
        return self.run(study_id, method, seed, settings)

    def set_run_state(self, run_id: int, state: str) -> None:
        with self._tx() as con:
            self._assert_open(con, run_id)
            con.execute("UPDATE runs SET state = ? WHERE id = ?", (state, run_id))

    def finish_run(self, run_id: int, result: dict[str, Any]) -> None:
        with self._tx() as con:
            self._assert_open(con, run_id)
            con.execute(
                "UPDATE runs SET state = 'finished', ended = ?, result = ? WHERE id = ?",
                (_now(), json.dumps(result), run_id),
            )

    @staticmethod
    def _assert_open(con: sqlite3.Connection, run_id: int) -> None:
        state = con.execute("SELECT state FROM runs WHERE id = ?", (run_id,)).fetchone()
        if state is None:
            raise StoreError(f"no run with id {run_id}")
        if state[0] == "finished":
            raise StoreError(f"run {run_id} is finished; finished records are never written")

    # --- evaluations and checkpoints -------------------------------------------------------
    def record(
        self,
        run_id: int,
        iteration: int,
        X: np.ndarray,
        costs: np.ndarray,
        metrics: np.ndarray,
        state: dict[str, Any] | None,
        nfev: int,
    ) -> None:
        """Commit one batch and the checkpoint after it, in one transaction."""
        now = _now()
        rows = [
            (run_id, iteration, i, *map(float, X[i]), float(costs[i]), *map(float, metrics[i]), now)
            for i in range(X.shape[0])
        ]
        marks = ", ".join("?" * len(rows[0]))
        with self._tx() as con:
            self._assert_open(con, run_id)
            con.executemany(f"INSERT INTO evaluations VALUES ({marks})", rows)
            con.execute(
                "INSERT INTO checkpoints VALUES (?, ?, ?, ?, ?)",
                (run_id, iteration, nfev, None if state is None else json.dumps(state), now),
            )

    def batches(self, run_id: int) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Committed batches by iteration: (X, costs, metrics)."""
        cols = ", ".join([*GAIN_NAMES, "cost", *METRIC_COLUMNS])
        rows = self._con.execute(
            f"SELECT iteration, {cols} FROM evaluations WHERE run_id = ? ORDER BY iteration, idx",
            (run_id,),
        ).fetchall()
        out: dict[int, list] = {}
        for r in rows:
            out.setdefault(r[0], []).append(r[1:])
        result = {}
        for it, rs in out.items():
            a = np.array(rs, dtype=float)
            result[it] = (a[:, :6], a[:, 6], a[:, 7:])
        return result

    def checkpoints(self, run_id: int) -> dict[int, tuple[int, dict[str, Any] | None]]:
        rows = self._con.execute(
            "SELECT iteration, nfev, state FROM checkpoints WHERE run_id = ? ORDER BY iteration",
            (run_id,),
        ).fetchall()
        return {r[0]: (r[1], None if r[2] is None else json.loads(r[2])) for r in rows}

    def evaluation_rows(self, study_id: int) -> tuple[list[str], list[tuple]]:
        """Every evaluation of a study, with its run's method and seed (for CSV export)."""
        cols = ["method", "seed", "iteration", "idx", *GAIN_NAMES, "cost", *METRIC_COLUMNS, "time"]
        rows = self._con.execute(
            "SELECT r.method, r.seed, e.iteration, e.idx, "
            + ", ".join(f"e.{c}" for c in [*GAIN_NAMES, "cost", *METRIC_COLUMNS, "time"])
            + " FROM evaluations e JOIN runs r ON r.id = e.run_id WHERE r.study_id = ? "
            "ORDER BY r.id, e.iteration, e.idx",
            (study_id,),
        ).fetchall()
        return cols, rows

    def counts(self, run_id: int) -> tuple[int, int]:
        """(evaluations, iterations) committed for a run."""
        n, it = self._con.execute(
            "SELECT COUNT(*), COUNT(DISTINCT iteration) FROM evaluations WHERE run_id = ?",
            (run_id,),
        ).fetchone()
        return int(n), int(it)
