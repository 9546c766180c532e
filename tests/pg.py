"""A throwaway PostgreSQL server for the tests: `initdb` + `pg_ctl` in a temporary folder.

PostgreSQL refuses to run as root, so as root both run as the `postgres` user through
`runuser` (the folder is handed to that user). The server listens on a free loopback port
and on a unix socket inside the folder, with durability switched off (`fsync=off`): a test
database is thrown away anyway. Each test gets its own database, copied from a migrated
template, so a test costs one `CREATE DATABASE`, not a migration.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

PG_USER = "postgres"  # the OS user the server runs as when we are root
DB_USER = "drivelab"  # the database role the tests connect as (a superuser)
TEMPLATE = "drivelab_template"
OWNER_FILE = "owner.pid"  # the process that started the server (to clean up after it)


def pg_bin() -> Path | None:
    """Debian's newest PostgreSQL binaries, or whatever `initdb` is on PATH."""
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=_major)
    if found:
        return Path(found[-1]).parent
    on_path = shutil.which("initdb")
    return Path(on_path).parent if on_path else None


def _major(path: str) -> int:
    try:
        return int(Path(path).parts[-3])
    except ValueError:
        return 0


def required() -> bool:
    return os.environ.get("DRIVELAB_TEST_POSTGRES", "") == "required"


def make_template(server: PgServer) -> None:
    """The template database: migrated to the newest schema once per session."""
    from db.engine import make_engine
    from db.migrate import upgrade

    url = server.new_database()
    engine = make_engine(url)
    upgrade(engine)
    engine.dispose()
    name = url.rsplit("/", 1)[1]
    server.admin(f"ALTER DATABASE {name} RENAME TO {TEMPLATE}")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class PgServer:
    folder: Path
    port: int
    bin_dir: Path
    _serial: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def socket_dir(self) -> Path:
        return self.folder / "sock"

    def url(self, database: str = "postgres") -> str:
        return f"postgresql+psycopg://{DB_USER}@127.0.0.1:{self.port}/{database}"

    def admin(self, sql: str) -> None:
        """One statement outside a transaction (CREATE/DROP DATABASE need that)."""
        import psycopg

        with psycopg.connect(
            host="127.0.0.1", port=self.port, user=DB_USER, dbname="postgres", autocommit=True
        ) as conn:
            conn.execute(sql)  # type: ignore[arg-type]

    def new_database(self, template: str | None = None) -> str:
        """A fresh database (empty, or a copy of `template`); its URL."""
        with self._lock:
            self._serial += 1
            name = f"t{os.getpid()}_{self._serial}"
        tmpl = f" TEMPLATE {template}" if template else " TEMPLATE template0"
        # FILE_COPY: a copy of the template's files, much faster than WAL-logging them.
        self.admin(f"CREATE DATABASE {name}{tmpl} STRATEGY FILE_COPY")
        return self.url(name)

    def drop_database(self, url: str) -> None:
        name = url.rsplit("/", 1)[1]
        self.admin(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")

    def stop(self) -> None:
        _stop(self.bin_dir, self.folder)


def _stop(bin_dir: Path, folder: Path) -> None:
    if (folder / "data" / "postmaster.pid").exists():
        _as_pg_user(
            [str(bin_dir / "pg_ctl"), "-D", str(folder / "data"), "-m", "immediate", "-w",
             "stop"]
        )  # fmt: skip
    shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stop_orphans(prefix: str) -> None:
    """Servers whose test process died without stopping them (killed by a timeout)."""
    for folder in Path(tempfile.gettempdir()).glob(prefix + "*"):
        try:
            owner = int((folder / OWNER_FILE).read_text())
        except (OSError, ValueError):
            continue
        if not _alive(owner):
            bin_dir = pg_bin()
            if bin_dir is not None:
                with contextlib.suppress(RuntimeError, OSError):
                    _stop(bin_dir, folder)


def _as_pg_user(cmd: list[str], check: bool = True) -> subprocess.CompletedProcess[str]:
    if os.geteuid() == 0:
        cmd = ["runuser", "-u", PG_USER, "--", *cmd]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if check and proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc


def start(
    *, durable: bool = False, extra_conf: dict[str, str] | None = None, prefix: str = "drivelab-pg-"
) -> PgServer:
    """initdb + start a server in a new temporary folder. `durable`: keep fsync on (for
    measurements that should see a real commit's cost)."""
    bin_dir = pg_bin()
    if bin_dir is None:
        raise RuntimeError(
            "PostgreSQL is not installed: `make setup` installs it (Debian: apt-get install"
            " postgresql)"
        )
    stop_orphans(prefix)
    folder = Path(tempfile.mkdtemp(prefix=prefix))
    (folder / OWNER_FILE).write_text(str(os.getpid()))
    folder.chmod(0o755)
    (folder / "sock").mkdir()
    if os.geteuid() == 0:
        pw = pwd.getpwnam(PG_USER)
        for p in (folder, folder / "sock"):
            os.chown(p, pw.pw_uid, pw.pw_gid)
    data = folder / "data"
    try:
        _as_pg_user(
            [str(bin_dir / "initdb"), "-D", str(data), "-U", DB_USER, "--auth=trust",
             "-E", "UTF8", "--locale=C", "--no-sync"]
        )  # fmt: skip
        port = _free_port()
        conf = {
            "listen_addresses": "'127.0.0.1'",
            "port": str(port),
            "unix_socket_directories": f"'{folder / 'sock'}'",
            "max_connections": "200",
            "shared_buffers": "128MB",
            "logging_collector": "off",
        }
        if not durable:
            conf.update(fsync="off", synchronous_commit="off", full_page_writes="off")
        conf.update(extra_conf or {})
        with open(data / "postgresql.conf", "a") as f:
            f.writelines(f"{k} = {v}\n" for k, v in conf.items())
        _as_pg_user(
            [str(bin_dir / "pg_ctl"), "-D", str(data), "-l", str(folder / "server.log"),
             "-w", "-t", "60", "start"]
        )  # fmt: skip
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return PgServer(folder=folder, port=port, bin_dir=bin_dir)


@contextlib.contextmanager
def running(**kwargs: object) -> object:
    server = start(**kwargs)  # type: ignore[arg-type]
    try:
        yield server
    finally:
        server.stop()
