"""Writing results so that nothing is half-written or mixed.

* :func:`atomic_write` writes one file under a temporary name and renames it; on any error the
  temporary file is removed and the error says what happened (a full disk, a read-only folder).
* :class:`OutputFolder` is the one policy of every command that writes a folder: the run writes
  into a staging folder beside the target; :meth:`OutputFolder.commit` then replaces the
  previous run's files (only with ``overwrite``, or for a command that owns the folder, such as
  ``demo``) and writes the manifest ``run.json`` last, listing the command, the pendulab version,
  the configuration's hash and every file written. A folder holding ``run.json`` is complete; one
  without it was not written by pendulab and is never overwritten.
* :func:`deferred_interrupt` holds Ctrl-C while results are written and re-raises it afterwards.
* A run claims its target with ``.NAME.claim`` beside it (created exclusively, removed when the run ends):
  two runs racing for one folder cannot both write it.
"""

from __future__ import annotations

import errno
import glob
import hashlib
import json
import os
import shutil
import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from pendulab.errors import ConfigError, PendulabError
from pendulab.version import __version__

MANIFEST = "run.json"


class OutputError(PendulabError, OSError):
    """Results could not be written (disk full, read-only, not a folder); nothing half-written is left."""


def os_error(path, e: OSError) -> OutputError:
    """A one-line :class:`OutputError` for an ``OSError`` while writing ``path``."""
    why = {errno.ENOSPC: "the disk is full", errno.EROFS: "the file system is read-only",
           errno.EACCES: "permission denied", errno.EDQUOT: "the disk quota is exceeded"}.get(e.errno, e.strerror or str(e))
    return OutputError(f"cannot write {str(path)!r}: {why}")


def atomic_write(path: Path, write) -> None:
    """Call ``write(file)`` on a temporary file beside ``path`` (opened ``w+b``, so h5py can use it too),
    then rename it to ``path``."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        with open(tmp, "w+b") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError) and not isinstance(e, PendulabError):
            raise os_error(path, e) from e
        raise


INTERRUPTS = (signal.SIGINT, signal.SIGTERM)  # both stop a command the same way: Ctrl-C, and a polite kill


@contextmanager
def deferred_interrupt():
    """Hold SIGINT and SIGTERM inside the block and raise :class:`KeyboardInterrupt` once it is done (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = {sig: signal.signal(sig, lambda s, f: received.append(s)) for sig in INTERRUPTS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if received:
        raise KeyboardInterrupt


@contextmanager
def recorded_interrupt():
    """Inside the block Ctrl-C (or SIGTERM) raises :class:`KeyboardInterrupt` as usual and is also recorded: the
    yielded ``interrupted()`` stays true, so a loop stops even when a library swallowed the exception
    (Numba compiling through ctypes callbacks drops it). Main thread only; elsewhere it records nothing."""
    received = []
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return

    def handler(sig, frame):
        received.append(sig)
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, handler) for sig in INTERRUPTS}
    try:
        yield lambda: bool(received)
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextmanager
def stop_requested():
    """Inside the block SIGINT (Ctrl-C) and SIGTERM raise nothing: the yielded ``stopped()`` turns true, for a
    real-time loop that must finish its sample, say STOP and write what it has. Main thread only."""
    received = []
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    previous = {sig: signal.signal(sig, lambda s, f: received.append(s)) for sig in INTERRUPTS}
    try:
        yield lambda: bool(received)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def config_hash(config) -> str:
    """SHA-256 of a configuration in canonical JSON (sorted keys), for ``run.json``."""
    text = json.dumps(config, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def read_manifest(folder: Path) -> dict | None:
    """The ``run.json`` of ``folder``, or None when it has none (or an unreadable one)."""
    try:
        return json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None


class OutputFolder:
    """The output folder of one command run; write into :attr:`path`, then :meth:`commit`.

    Checked when constructed, before any work: ``target`` must not be a file; an existing
    non-empty ``target`` must hold a previous pendulab run (``run.json``), which is replaced only
    with ``overwrite`` or when ``owner`` is that run's command (the folder is the command's own).
    """

    def __init__(self, target, command: str, arguments: dict | None = None, *, overwrite: bool = False,
                 owner: bool = False, option: str = "--out"):
        self.target = Path(target)
        self.command, self.arguments = command, dict(arguments or {})
        self.previous = None
        t = self.target
        if t.exists() and not t.is_dir():
            raise ConfigError(f"{option} = {str(t)!r}: is a file; give a folder (new, or one a previous run wrote)")
        if t.is_dir() and any(t.iterdir()):
            self.previous = read_manifest(t)
            if self.previous is None:
                raise ConfigError(f"{option} = {str(t)!r}: holds files that no pendulab run wrote (no {MANIFEST}); "
                                  "give a new or empty folder")
            if not (overwrite or (owner and self.previous.get("command") == command)):
                what = " ".join(str(v) for v in (self.previous.get("command"), self.previous.get("experiment")) if v)
                raise ConfigError(f"{option} = {str(t)!r}: holds a previous run (pendulab {what}, finished "
                                  f"{self.previous.get('finished', '?')}); give --overwrite to replace it, or "
                                  f"another {option}")
        self.path = t.parent / f".{t.name}.staging-{os.getpid()}"
        try:
            t.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise os_error(t, e) from e
        self.claim = self._claim(option)
        self._remove_dead_staging()
        try:
            shutil.rmtree(self.path, ignore_errors=True)
            self.path.mkdir()
        except OSError as e:
            self.claim.unlink(missing_ok=True)
            raise os_error(t, e) from e
        self.started = time.time()

    def _claim(self, option: str) -> Path:
        """Claim the target for this run: ``.NAME.claim`` beside it, created exclusively, holds this process's id
        until the run commits or aborts. A live run's claim refuses a second run; a dead run's is taken over."""
        claim = self.target.parent / f".{self.target.name}.claim"
        for _ in range(2):
            try:
                fd = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid = int(claim.read_text() or 0)
                except (OSError, ValueError):
                    pid = 0
                if pid and _alive(pid):
                    raise ConfigError(f"{option} = {str(self.target)!r}: another pendulab run (process {pid}) is "
                                      f"writing there; wait for it to finish, or give another {option}") from None
                claim.unlink(missing_ok=True)  # its run was killed: the claim is stale
                continue
            except OSError as e:
                raise os_error(self.target, e) from e
            with os.fdopen(fd, "w") as f:
                f.write(str(os.getpid()))
            return claim
        raise ConfigError(f"{option} = {str(self.target)!r}: another pendulab run claimed it at the same moment; "
                          f"give another {option}")

    def _remove_dead_staging(self) -> None:
        """Remove the staging folders that killed runs (SIGKILL, power loss: nothing to catch) left beside the
        target: ``.NAME.staging-PID`` of a process that no longer runs. Called with the claim held."""
        for old in self.target.parent.glob(f".{glob.escape(self.target.name)}.staging-*"):
            pid = old.name.rpartition("-")[2]
            if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
                shutil.rmtree(old, ignore_errors=True)

    def final(self, path) -> Path:
        """Where a file written under :attr:`path` ends up after :meth:`commit`."""
        return self.target / Path(path).relative_to(self.path)

    def commit(self, config=None, extra: dict | None = None) -> list[Path]:
        """Replace the previous run by the staged files and write ``run.json`` last; returns the final paths."""
        with deferred_interrupt():
            files = sorted(p.relative_to(self.path).as_posix() for p in self.path.rglob("*") if p.is_file())
            manifest = {
                "command": self.command,
                "arguments": {k: v if isinstance(v, (bool, int, float, str, type(None))) else str(v)
                              for k, v in self.arguments.items()},
                "pendulab_version": __version__,
                "config_sha256": None if config is None else config_hash(config),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(self.started)),
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "files": files, **(extra or {}),
            }
            try:
                if self.previous is not None:
                    self._remove_previous()
                if self.target.is_dir() and not any(self.target.iterdir()):
                    self.target.rmdir()
                if not self.target.exists():
                    atomic_write(self.path / MANIFEST, lambda f: f.write(json.dumps(manifest, indent=2).encode()))
                    os.replace(self.path, self.target)
                else:  # a folder that also holds files of the user's: move the run in beside them
                    for entry in sorted(self.path.iterdir()):
                        os.replace(entry, self.target / entry.name)
                    atomic_write(self.target / MANIFEST, lambda f: f.write(json.dumps(manifest, indent=2).encode()))
                    self.path.rmdir()
            except OSError as e:
                raise os_error(self.target, e) from e
            self.claim.unlink(missing_ok=True)
        return [self.target / f for f in files]

    def _remove_previous(self) -> None:
        (self.target / MANIFEST).unlink(missing_ok=True)
        for name in self.previous.get("files", []):
            p = (self.target / name).resolve()
            if self.target.resolve() in p.parents:
                p.unlink(missing_ok=True)
        for d in sorted((d for d in self.target.rglob("*") if d.is_dir()), key=lambda d: -len(d.parts)):
            if not any(d.iterdir()):
                d.rmdir()

    def abort(self) -> None:
        """Remove the staging folder and the claim: the target keeps the previous run, untouched."""
        shutil.rmtree(self.path, ignore_errors=True)
        self.claim.unlink(missing_ok=True)

    def __enter__(self) -> OutputFolder:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is not None:
            self.abort()
        self.claim.unlink(missing_ok=True)
        if isinstance(value, OutputError) and str(self.path) in str(value):  # name the folder the user gave
            raise OutputError(str(value).replace(str(self.path), str(self.target))) from value
