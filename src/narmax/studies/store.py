"""A durable, resumable result store for long studies (Monte-Carlo runs, grid searches).

A :class:`ResultStore` is one SQLite file holding the results of one study: one JSON payload per task
key.  Each :meth:`ResultStore.put` is its own committed transaction (WAL journal, ``synchronous=FULL``),
so killing the process at any moment loses at most the tasks that were still running, and rerunning the
study computes only the keys that are missing (:meth:`ResultStore.done_keys`).

The store remembers the study *kind* and its *configuration* (as canonical JSON with sorted keys and its
SHA-256).  Opening an existing store with another kind or configuration is refused with a
:class:`~narmax.errors.StoreError` naming the differing keys, and nothing in the file is changed — so
results computed under different settings can never be mixed.

Layout (format version 1)::

    meta(key TEXT PRIMARY KEY, value TEXT)  -- format, format_version, kind, config, config_sha256, created
    results(key TEXT PRIMARY KEY, payload TEXT NOT NULL, created REAL)

The file can be inspected with any SQLite client, e.g.
``sqlite3 study.db "select key, payload from results"``.  SQLite's WAL mode needs a local file system
(not NFS); several processes may read and write the same store (writes are serialised by SQLite).
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from ..errors import StoreError
from ..io import to_jsonable

__all__ = ["ResultStore", "canonical_json", "config_hash", "STORE_FORMAT", "STORE_FORMAT_VERSION"]

#: Value of ``meta.format`` that marks a narmax result store.
STORE_FORMAT = "narmax-result-store"
#: Current layout version (``meta.format_version``).
STORE_FORMAT_VERSION = 1

_BUSY_TIMEOUT_S = 30.0
_MAX_DIFFS_SHOWN = 6


def canonical_json(obj: Any) -> str:
    """Canonical JSON text of an object: keys sorted, no whitespace, NumPy types converted.

    Parameters
    ----------
    obj : object
        Anything :func:`narmax.io.to_jsonable` accepts.

    Returns
    -------
    str
        The same text for equal objects (tuples and lists are equal, ``1`` and ``1.0`` are not).
    """
    return json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def config_hash(config: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of :func:`canonical_json` of a configuration.

    Parameters
    ----------
    config : mapping
        The configuration.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    return hashlib.sha256(canonical_json(config).encode("utf-8")).hexdigest()


def _short(value: Any, width: int = 40) -> str:
    text = json.dumps(value, sort_keys=True, ensure_ascii=False)
    return text if len(text) <= width else text[: width - 3] + "..."


def _diff(stored: Any, given: Any, prefix: str = "") -> list[str]:
    """Dotted paths where two JSON trees differ, with short descriptions."""
    if isinstance(stored, dict) and isinstance(given, dict):
        out: list[str] = []
        for k in sorted(set(stored) | set(given)):
            p = f"{prefix}{k}"
            if k not in given:
                out.append(f"{p} (only in the stored config)")
            elif k not in stored:
                out.append(f"{p} (not in the stored config)")
            else:
                out.extend(_diff(stored[k], given[k], p + "."))
        return out
    if stored == given and type(stored) is type(given):
        return []
    return [f"{prefix.rstrip('.') or '(config)'}: stored {_short(stored)}, given {_short(given)}"]


class ResultStore:
    """Durable key → JSON-payload store for the results of one study.

    Parameters
    ----------
    path : str or path-like
        The SQLite file.  It is created (with missing parent directories) if it does not exist.
    config : mapping, optional
        The study configuration.  Stored on creation; on reopening it must equal the stored one.
        ``None`` opens an existing store whatever its configuration (for inspection and reports).
    kind : str, optional
        The study kind (e.g. ``"montecarlo"``, ``"scale-search"``); same rules as ``config``.

    Raises
    ------
    StoreError
        If the file is not a narmax result store, is corrupt, cannot be created or written, or belongs to a
        different kind or configuration (the one-line message names the differing keys).

    Examples
    --------
    >>> with ResultStore("study.db", {"n_runs": 100, "seed": 0}, "montecarlo") as store:  # doctest: +SKIP
    ...     for key in sorted({"run-0000", "run-0001"} - store.done_keys()):
    ...         store.put(key, {"terms": ["u(n-1)"]})
    """

    def __init__(
        self, path: str | os.PathLike[str], config: Mapping[str, Any] | None = None, kind: str | None = None
    ) -> None:
        self.path = Path(path)
        self._lock = threading.RLock()
        self._conn: sqlite3.Connection | None = None
        if config is not None and not isinstance(config, Mapping):
            raise StoreError(f"store config must be a mapping, got {type(config).__name__}")
        if kind is not None and (not isinstance(kind, str) or not kind):
            raise StoreError(f"store kind must be a non-empty string, got {kind!r}")
        if (config is None) != (kind is None):
            raise StoreError(
                "give both config and kind to create or check a store, or neither to inspect one"
            )
        try:
            given_json = canonical_json(dict(config)) if config is not None else None
        except TypeError as exc:
            raise StoreError(f"store config is not JSON-serialisable: {exc}") from exc

        where = str(self.path)
        if self.path.is_dir():
            raise StoreError(f"result store {where!r} is a directory")
        if config is None and not self.path.exists():
            raise StoreError(f"no result store at {where!r}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(
                f"cannot create the directory of result store {where!r}: {exc.strerror or exc}"
            ) from exc
        try:
            conn = sqlite3.connect(
                str(self.path), timeout=_BUSY_TIMEOUT_S, isolation_level=None, check_same_thread=False
            )
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open result store {where!r}: {exc}") from exc
        try:
            self._open(conn, given_json, kind)
        except BaseException:
            conn.close()
            raise
        self._conn = conn

    # -- opening -------------------------------------------------------------------------------------------

    def _open(self, conn: sqlite3.Connection, given_json: str | None, kind: str | None) -> None:
        where = str(self.path)
        try:
            tables = self._tables(conn)
            if not tables:
                if given_json is None or kind is None:
                    raise StoreError(f"{where!r} is empty, not a narmax result store")
                self._pragmas(conn)
                conn.execute("BEGIN IMMEDIATE")
                try:
                    if not self._tables(conn):  # nobody initialised it meanwhile
                        self._create(conn, given_json, kind)
                    conn.execute("COMMIT")
                except BaseException:
                    conn.execute("ROLLBACK")
                    raise
                tables = self._tables(conn)
            if "meta" not in tables or "results" not in tables:
                raise StoreError(f"{where!r} is an SQLite database but not a narmax result store")
            meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            if meta.get("format") != STORE_FORMAT:
                raise StoreError(f"{where!r} is an SQLite database but not a narmax result store")
            version = meta.get("format_version")
            if version != str(STORE_FORMAT_VERSION):
                raise StoreError(
                    f"result store {where!r} has format version {version}; "
                    f"this narmax reads version {STORE_FORMAT_VERSION}"
                )
            for required in ("kind", "config", "config_sha256"):
                if required not in meta:
                    raise StoreError(f"result store {where!r} is damaged: meta.{required} is missing")
            self._kind = meta["kind"]
            self._config_json = meta["config"]
            self._config_sha256 = meta["config_sha256"]
            if hashlib.sha256(self._config_json.encode("utf-8")).hexdigest() != self._config_sha256:
                raise StoreError(
                    f"result store {where!r} is damaged: the stored config does not match its hash"
                )
            if kind is not None and kind != self._kind:
                raise StoreError(f"result store {where!r} holds {self._kind!r} results, not {kind!r}")
            if given_json is not None and given_json != self._config_json:
                diffs = _diff(json.loads(self._config_json), json.loads(given_json)) or ["(config)"]
                shown = "; ".join(diffs[:_MAX_DIFFS_SHOWN])
                if len(diffs) > _MAX_DIFFS_SHOWN:
                    shown += f"; and {len(diffs) - _MAX_DIFFS_SHOWN} more"
                raise StoreError(
                    f"result store {where!r} belongs to a different configuration ({shown}); "
                    "use another store path or the original settings"
                )
            self._pragmas(conn)
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{where!r} is not a narmax result store or is corrupt ({exc})") from exc

    @staticmethod
    def _tables(conn: sqlite3.Connection) -> set[str]:
        return {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}

    @staticmethod
    def _pragmas(conn: sqlite3.Connection) -> None:
        conn.execute(f"PRAGMA busy_timeout={int(_BUSY_TIMEOUT_S * 1000)}")
        conn.execute("PRAGMA journal_mode=WAL").fetchone()
        conn.execute("PRAGMA synchronous=FULL")

    @staticmethod
    def _create(conn: sqlite3.Connection, config_json: str, kind: str) -> None:
        conn.execute("CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT)")
        conn.execute("CREATE TABLE results(key TEXT PRIMARY KEY, payload TEXT NOT NULL, created REAL)")
        rows = {
            "format": STORE_FORMAT,
            "format_version": str(STORE_FORMAT_VERSION),
            "kind": kind,
            "config": config_json,
            "config_sha256": hashlib.sha256(config_json.encode("utf-8")).hexdigest(),
            "created": repr(time.time()),
        }
        conn.executemany("INSERT INTO meta(key, value) VALUES (?, ?)", rows.items())

    # -- properties ----------------------------------------------------------------------------------------

    @property
    def kind(self) -> str:
        """The study kind recorded in the store."""
        return self._kind

    @property
    def config(self) -> dict[str, Any]:
        """The configuration recorded in the store (a fresh copy)."""
        return json.loads(self._config_json)

    @property
    def config_sha256(self) -> str:
        """SHA-256 of the canonical JSON of the configuration."""
        return self._config_sha256

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._conn is None

    # -- data ----------------------------------------------------------------------------------------------

    def _c(self) -> sqlite3.Connection:
        if self._conn is None:
            raise StoreError(f"result store {str(self.path)!r} is closed")
        return self._conn

    def _query(self, sql: str, params: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        with self._lock:
            try:
                return self._c().execute(sql, params).fetchall()
            except sqlite3.DatabaseError as exc:
                raise StoreError(f"result store {str(self.path)!r}: {exc}") from exc

    def done_keys(self) -> set[str]:
        """Keys of all stored results.

        Returns
        -------
        set of str
            The keys.
        """
        return {r[0] for r in self._query("SELECT key FROM results")}

    def put(self, key: str, payload: Mapping[str, Any]) -> None:
        """Store one result and commit it immediately.

        Parameters
        ----------
        key : str
            Task key (non-empty).  An existing result with this key is replaced.
        payload : mapping
            JSON-able result; NumPy scalars and arrays, tuples, paths and dataclasses are converted
            (:func:`narmax.io.to_jsonable`), non-finite floats are kept.

        Raises
        ------
        StoreError
            If the key or payload is invalid or the write fails.
        """
        if not isinstance(key, str) or not key:
            raise StoreError(f"result key must be a non-empty string, got {key!r}")
        if not isinstance(payload, Mapping):
            raise StoreError(f"result payload for {key!r} must be a mapping, got {type(payload).__name__}")
        try:
            text = json.dumps(to_jsonable(dict(payload), where="payload"), ensure_ascii=False)
        except (TypeError, ValueError) as exc:
            raise StoreError(f"result payload for {key!r} is not JSON-serialisable: {exc}") from exc
        # A single statement in autocommit mode is one transaction, committed (and fsync-ed) on return.
        self._query(
            "INSERT OR REPLACE INTO results(key, payload, created) VALUES (?, ?, ?)", (key, text, time.time())
        )

    def get(self, key: str, default: Any = None) -> Any:
        """The payload stored under ``key``, or ``default``.

        Parameters
        ----------
        key : str
            Task key.
        default : object, optional
            Returned if the key is absent.

        Returns
        -------
        dict or object
            A fresh dict decoded from the stored JSON, or ``default``.
        """
        rows = self._query("SELECT payload FROM results WHERE key = ?", (key,))
        return json.loads(rows[0][0]) if rows else default

    def __getitem__(self, key: str) -> dict[str, Any]:
        rows = self._query("SELECT payload FROM results WHERE key = ?", (key,))
        if not rows:
            raise KeyError(key)
        return json.loads(rows[0][0])

    def __contains__(self, key: object) -> bool:
        return (
            bool(self._query("SELECT 1 FROM results WHERE key = ?", (key,)))
            if isinstance(key, str)
            else False
        )

    def items(self) -> list[tuple[str, dict[str, Any]]]:
        """All results, sorted by key (plain string order, so zero-pad numbered keys).

        Returns
        -------
        list of (str, dict)
            ``(key, payload)`` pairs.
        """
        return [(k, json.loads(p)) for k, p in self._query("SELECT key, payload FROM results ORDER BY key")]

    def __iter__(self) -> Iterator[str]:
        return iter([r[0] for r in self._query("SELECT key FROM results ORDER BY key")])

    def __len__(self) -> int:
        return int(self._query("SELECT COUNT(*) FROM results")[0][0])

    def check(self) -> None:
        """Verify the file: SQLite integrity check and every payload decodes as a JSON object.

        Raises
        ------
        StoreError
            Describing the first problem found.
        """
        status = self._query("PRAGMA integrity_check")
        if [r[0] for r in status] != ["ok"]:
            raise StoreError(f"result store {str(self.path)!r} is corrupt: {status[0][0]}")
        for key, text in self._query("SELECT key, payload FROM results"):
            try:
                ok = isinstance(json.loads(text), dict)
            except ValueError:
                ok = False
            if not ok:
                raise StoreError(f"result store {str(self.path)!r}: payload of {key!r} is not a JSON object")

    # -- lifetime ------------------------------------------------------------------------------------------

    def close(self) -> None:
        """Close the database connection (idempotent)."""
        with self._lock:
            if self._conn is not None:
                try:
                    self._conn.close()
                finally:
                    self._conn = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        conn = getattr(self, "_conn", None)
        if conn is not None:
            try:
                conn.close()
            except Exception:  # noqa: BLE001 - interpreter shutdown
                pass

    def __reduce__(self) -> Any:
        raise TypeError(
            "a ResultStore cannot be sent to other processes; write results in the parent process"
        )

    def __repr__(self) -> str:
        state = "closed" if self._conn is None else f"{len(self)} results"
        return f"ResultStore({str(self.path)!r}, kind={getattr(self, '_kind', None)!r}, {state})"
