"""Database location, engine and sessions.

SQLite in WAL mode is the embedded default (`~/.drivelab/drivelab.db`); `DRIVELAB_DB_URL`
takes any SQLAlchemy URL instead. Artifacts (checkpoints, uploads) live in a folder beside
the database, so copying the data folder copies everything.
"""

from __future__ import annotations

import contextlib
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pydantic_settings import BaseSettings, SettingsConfigDict
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

DEFAULT_HOME = Path("~/.drivelab")
SQLITE_BUSY_TIMEOUT_S = 30.0  # how long a connection waits for another one's write lock
# Every SQLite connection that writes: the engine's, and the vote store's own
# (backend/studies/voting.py). NORMAL in WAL mode survives a killed process (only power
# loss can drop the last commits), and is several times faster than FULL for the many
# small job writes.
SQLITE_PRAGMAS = (
    "PRAGMA journal_mode=WAL",
    "PRAGMA synchronous=NORMAL",
    "PRAGMA foreign_keys=ON",
)


class StoreSettings(BaseSettings):
    """Where the data lives, from the environment: `DRIVELAB_DB_URL`, `DRIVELAB_HOME`.

    Read afresh at each call (tests and `drivelab` commands change the environment)."""

    model_config = SettingsConfigDict(env_prefix="DRIVELAB_", extra="ignore")

    db_url: str | None = None
    home: Path = DEFAULT_HOME

    @property
    def home_dir(self) -> Path:
        return self.home.expanduser()


def default_url() -> str:
    store = StoreSettings()
    if store.db_url:
        return store.db_url
    return f"sqlite:///{store.home_dir / 'drivelab.db'}"


def data_dir(url: str) -> Path:
    """The data folder: beside a SQLite file, else `DRIVELAB_HOME` (default ~/.drivelab)."""
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
        return Path(parsed.database).expanduser().resolve().parent
    return StoreSettings().home_dir


def artifact_dir(url: str) -> Path:
    return data_dir(url) / "artifacts"


def is_sqlite(engine: Engine) -> bool:
    return engine.dialect.name == "sqlite"


def make_engine(url: str | None = None, **kwargs: Any) -> Engine:
    url = url or default_url()
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        # A bounded pool makes an async route wait on the event loop for a connection that
        # only the loop can return (see below): a large overflow, within the server's
        # max_connections (100 by default; raise it for several API processes).
        return create_engine(
            url,
            pool_pre_ping=True,
            pool_size=kwargs.pop("pool_size", 16),
            max_overflow=kwargs.pop("max_overflow", 64),
            **kwargs,
        )

    if parsed.database not in (None, "", ":memory:"):
        Path(parsed.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
    if parsed.database in (None, "", ":memory:"):
        engine = create_engine(url, connect_args={"check_same_thread": False}, **kwargs)
    else:
        engine = create_engine(
            url,
            # Workers and API threads share connections from the pool; SQLite itself
            # serialises writers. The overflow is unbounded on purpose: an SQLite connection
            # is just an open file, and a bounded pool can make an async route wait for a
            # connection on the event loop, which is the very thread that would return one.
            connect_args={"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT_S},
            pool_size=kwargs.pop("pool_size", 16),
            max_overflow=kwargs.pop("max_overflow", -1),
            **kwargs,
        )

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        # Take transaction control from the sqlite3 module so that BEGIN IMMEDIATE works.
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        for pragma in SQLITE_PRAGMAS:
            cur.execute(pragma)
        cur.execute(f"PRAGMA busy_timeout={int(SQLITE_BUSY_TIMEOUT_S * 1000)}")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Any) -> None:
        # Writers take the write lock up front: a deferred transaction that reads and then
        # writes can fail with SQLITE_BUSY when another process committed in between,
        # whatever the busy timeout. Readers stay deferred and never block anyone.
        mode = conn.get_execution_options().get("sqlite_begin", "DEFERRED")
        conn.exec_driver_sql(f"BEGIN {mode}")

    return engine


def writer(engine: Engine) -> Engine:
    """The same engine (same pool) whose transactions take the SQLite write lock at BEGIN."""
    if is_sqlite(engine):
        return engine.execution_options(sqlite_begin="IMMEDIATE")
    return engine


class Database:
    """One engine with a read session factory and a write session factory."""

    def __init__(self, url: str | None = None, engine: Engine | None = None) -> None:
        self.url = url or default_url()
        self.engine = engine or make_engine(self.url)
        self.write_engine = writer(self.engine)
        self._read = sessionmaker(self.engine, expire_on_commit=False)
        self._write = sessionmaker(self.write_engine, expire_on_commit=False)
        parsed = make_url(self.url)
        self._lookup_path: str | None = None
        if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
            self._lookup_path = str(Path(parsed.database).expanduser())
        self._lookup_pg = self.engine.dialect.name == "postgresql"
        self._lookup_local = threading.local()
        self._lookup_conns: list[Any] = []
        self._lookup_lock = threading.Lock()

    @property
    def data_dir(self) -> Path:
        return data_dir(self.url)

    @property
    def artifact_dir(self) -> Path:
        return artifact_dir(self.url)

    @contextmanager
    def read(self) -> Iterator[Session]:
        with self._read() as session:
            yield session

    @contextmanager
    def write(self) -> Iterator[Session]:
        """One transaction: committed on success, rolled back whole on any error."""
        with self._write() as session, session.begin():
            yield session

    @property
    def has_lookup(self) -> bool:
        """Whether `lookup` works: an SQLite file or PostgreSQL (not SQLite in memory)."""
        return self._lookup_path is not None or self._lookup_pg

    def lookup(self, sql: str, params: tuple[Any, ...] = ()) -> tuple[Any, ...] | None:
        """The first row of one small read on this thread's own read-only connection.

        For the hot reads of the API (a revision check before a cached answer): a session
        costs ~100 µs to open, begin, roll back and close around a lookup that takes 2 µs.
        One statement is one snapshot, so use it only for a read that stands alone.
        Placeholders are `?` on every store. On PostgreSQL the connection is its own (in
        autocommit, read-only), not one of the pool's: one round trip a lookup.
        """
        if self._lookup_pg:
            return self._pg_lookup(sql, params)
        if self._lookup_path is None:
            raise RuntimeError("lookup needs an SQLite file or PostgreSQL; check has_lookup first")
        conn: sqlite3.Connection | None = getattr(self._lookup_local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(
                self._lookup_path, isolation_level=None, check_same_thread=True, timeout=30
            )
            conn.execute("PRAGMA query_only=ON")
            self._lookup_local.conn = conn
            with self._lookup_lock:
                self._lookup_conns.append(conn)
        row: tuple[Any, ...] | None = conn.execute(sql, params).fetchone()
        return row

    def _pg_lookup(self, sql: str, params: tuple[Any, ...]) -> tuple[Any, ...] | None:
        query = sql.replace("%", "%%").replace("?", "%s")
        for attempt in (1, 2):
            conn = getattr(self._lookup_local, "conn", None)
            if conn is None:
                cargs, cparams = self.engine.dialect.create_connect_args(self.engine.url)
                conn = self.engine.dialect.loaded_dbapi.connect(*cargs, **cparams)
                conn.autocommit = True
                conn.execute("SET default_transaction_read_only = on")
                self._lookup_local.conn = conn
                with self._lookup_lock:
                    self._lookup_conns.append(conn)
            try:
                row: tuple[Any, ...] | None = conn.execute(query, params).fetchone()
                return row
            except self.engine.dialect.loaded_dbapi.OperationalError:
                # The server closed it (a restart, an idle timeout): one new connection.
                self._lookup_local.conn = None
                with contextlib.suppress(Exception):
                    conn.close()
                if attempt == 2 or not conn.closed:
                    raise
        return None

    def dispose(self) -> None:
        with self._lookup_lock:
            conns, self._lookup_conns = self._lookup_conns, []
        for conn in conns:
            # An SQLite one made in another thread refuses; it closes when it is freed.
            with contextlib.suppress(sqlite3.ProgrammingError):
                conn.close()
        self._lookup_local = threading.local()
        self.engine.dispose()
