"""Outputs that are either complete or absent, and deletion that only touches srvo's own folders.

Every command that writes a folder (``synth``, ``degrade``, ``sr``, ``suite``, ``train``) goes
through :class:`AtomicDir`:

1. :func:`check_output` refuses an output that is, contains or is inside one of the inputs, a
   file where a folder is expected, and an existing folder unless ``overwrite`` is set; with
   ``overwrite`` it still refuses a non-empty folder without srvo's marker file
   (:data:`MARKER`), so ``--overwrite`` can never delete unrelated data.
2. Everything is written into a hidden temporary sibling ``.NAME.srvo-tmp-XXXX``, beside a
   lock file ``.NAME.srvo-tmp-XXXX.lock`` that the writer holds (``flock``) while it runs.
3. On success the marker is written and the sibling is renamed into place (the old folder, if
   any, is renamed aside first and deleted only after the new one is in place). On an error the
   sibling is removed; after a kill it is left behind and removed by the next run, which
   takes only siblings whose lock is free: a second writer of the same output started while
   the first still runs leaves the first one's folder alone (it used to delete it, and the
   first then committed a sequence without its ``camera.txt``), and the later of the two to
   finish is refused at commit (:class:`~srvo.errors.OutputExistsError`) unless ``overwrite``.

Single files (checkpoints, tables, ONNX exports) use :func:`atomic_write_bytes` /
:func:`atomic_write_text`: a temporary sibling file, then :func:`os.replace`.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType

try:
    import fcntl
except ImportError:  # not POSIX: no locks, a stale sibling is any sibling (the old rule)
    fcntl = None  # type: ignore[assignment]

from srvo.errors import OutputExistsError, UnsafeOutputError

__all__ = [
    "MARKER",
    "AtomicDir",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "check_output",
    "mark_output",
]

MARKER = ".srvo-output"
"""The file srvo writes into every output folder; ``overwrite`` only deletes folders with it."""

_TMP_TAG = ".srvo-tmp-"
_OLD_TAG = ".srvo-old-"


def _resolved(path: str | Path) -> Path:
    return Path(path).expanduser().resolve(strict=False)


def check_output(
    out: str | Path, *, inputs: Iterable[str | Path] = (), overwrite: bool = False
) -> Path:
    """Checks that writing the folder ``out`` is safe; returns it resolved.

    Raises:
        UnsafeOutputError: ``out`` is, contains or is inside an input; it is not a folder; or
            ``overwrite`` would delete a non-empty folder srvo did not write.
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
    """
    target = _resolved(out)
    for item in inputs:
        source = _resolved(item)
        if target == source:
            raise UnsafeOutputError(f"output {out} is the input {item}; choose another folder")
        if target in source.parents:
            raise UnsafeOutputError(
                f"output {out} contains the input {item}; choose another folder"
            )
        if source in target.parents:
            raise UnsafeOutputError(
                f"output {out} is inside the input {item}; choose another folder"
            )
    for parent in target.parents:
        if parent.exists() and not parent.is_dir():
            raise UnsafeOutputError(f"cannot write {out}: {parent} is a file, not a folder")
    if target.is_symlink() or (target.exists() and not target.is_dir()):
        raise UnsafeOutputError(f"output {out} exists and is not a folder; refusing to replace it")
    if target.exists():
        if not overwrite:
            raise OutputExistsError(out)
        if not (target / MARKER).is_file() and any(target.iterdir()):
            raise UnsafeOutputError(
                f"{out} exists but was not written by srvo (no {MARKER} file in it); "
                "refusing to delete it, remove it yourself or choose another folder"
            )
    return target


def check_output_file(path: str | Path, *, inputs: Iterable[str | Path] = ()) -> Path:
    """Checks, before any work, that the file ``path`` can be written; returns it resolved.

    A long run that fails at its last step (a missing folder) loses its work, so commands
    check every output file first.

    Raises:
        UnsafeOutputError: ``path`` is a folder; its folder does not exist or is a file; or it
            is an existing file of an input folder (writing it would replace input data).
    """
    target = _resolved(path)
    if target.is_dir():
        raise UnsafeOutputError(f"output {path} is a folder; give a file name")
    parent = target.parent
    if not parent.is_dir():
        what = "is a file, not a folder" if parent.exists() else "does not exist"
        raise UnsafeOutputError(f"cannot write {path}: the folder {parent} {what}")
    for item in inputs:
        source = _resolved(item)
        if target.exists() and (target == source or source in target.parents):
            raise UnsafeOutputError(
                f"output {path} is a file of the input {item}; writing it would replace input "
                "data, choose another path"
            )
    return target


def mark_output(folder: str | Path, kind: str) -> None:
    """Writes srvo's marker file into ``folder`` (what made it, for :func:`check_output`)."""
    from srvo import __version__

    record = {"written_by": "srvo", "version": __version__, "kind": kind}
    (Path(folder) / MARKER).write_text(json.dumps(record) + "\n")


_LOCK_SUFFIX = ".lock"
_ORPHAN_LOCK_AGE_SECS = 60.0  # a lock file without its folder is left alone this long


def _try_lock(path: Path) -> int | None:
    """An open descriptor of ``path`` holding its exclusive lock, or ``None`` when another
    process holds it (or it cannot be opened). Without ``fcntl`` every lock is free."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        return None
    if fcntl is not None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
    return fd


def _remove_stale(target: Path) -> None:
    """Removes temporary siblings of ``target`` that an interrupted run left behind.

    A staging folder counts as left behind only when its lock file is free: its writer has
    exited (a kill releases the lock), so a concurrent writer's folder is never touched.
    """
    for stale in target.parent.glob(f".{target.name}{_TMP_TAG}*"):
        if stale.is_symlink() or not stale.is_dir():
            continue
        lock = stale.with_name(stale.name + _LOCK_SUFFIX)
        fd = _try_lock(lock)  # a folder without a lock file is nobody's: the lock is made first
        if fd is None:
            continue  # a live writer's
        shutil.rmtree(stale, ignore_errors=True)
        os.close(fd)
        lock.unlink(missing_ok=True)
    # A lock whose folder is gone: its writer died between the two. A young one may be a
    # writer that has made its lock and not yet locked it or made its folder.
    for lock in target.parent.glob(f".{target.name}{_TMP_TAG}*{_LOCK_SUFFIX}"):
        try:
            young = time.time() - lock.stat().st_mtime < _ORPHAN_LOCK_AGE_SECS
        except OSError:
            continue
        if young or lock.with_name(lock.name[: -len(_LOCK_SUFFIX)]).exists():
            continue
        fd = _try_lock(lock)
        if fd is not None:
            os.close(fd)
            lock.unlink(missing_ok=True)
    for stale in target.parent.glob(f".{target.name}{_OLD_TAG}*"):
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale, ignore_errors=True)


class AtomicDir:
    """A folder written in a temporary sibling and renamed into place on :meth:`commit`.

    Use as a context manager: the body writes into :attr:`staging`; a clean exit commits, an
    exception (or Ctrl-C) discards the staging folder and leaves ``out`` as it was.

    Args:
        out: The folder to produce.
        kind: What it is (recorded in the marker), e.g. ``"sequence"``.
        inputs: Folders or files the command reads; ``out`` must not overlap them.
        overwrite: Replace an existing srvo-written ``out``.

    Raises:
        UnsafeOutputError / OutputExistsError: See :func:`check_output`.
    """

    def __init__(
        self,
        out: str | Path,
        *,
        kind: str,
        inputs: Iterable[str | Path] = (),
        overwrite: bool = False,
    ) -> None:
        self.out = Path(out)
        self.kind = kind
        self.overwrite = overwrite
        self._inputs = [Path(p) for p in inputs]
        self._target = check_output(out, inputs=self._inputs, overwrite=overwrite)
        try:
            self._target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise UnsafeOutputError(f"cannot create the parent of {out}: {error}") from None
        _remove_stale(self._target)
        # The lock first, then the folder of the same name: a folder never exists unlocked.
        try:
            fd, lock = tempfile.mkstemp(
                prefix=f".{self._target.name}{_TMP_TAG}",
                suffix=_LOCK_SUFFIX,
                dir=self._target.parent,
            )
        except OSError as error:
            raise UnsafeOutputError(f"cannot write into {self._target.parent}: {error}") from None
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # new and ours: cannot be held
        self._lock_fd: int | None = fd
        self._lock = Path(lock)
        self.staging = self._lock.with_name(self._lock.name[: -len(_LOCK_SUFFIX)])
        try:
            self.staging.mkdir(mode=0o700)
        except OSError as error:
            self._release()
            raise UnsafeOutputError(f"cannot write into {self._target.parent}: {error}") from None
        self.done = False

    def _release(self) -> None:
        """Unlocks and deletes the lock file (after the folder has moved or gone)."""
        if self._lock_fd is not None:
            # Closed first (an open file cannot be deleted everywhere); the folder it guarded
            # has already been renamed or removed, so nothing is left to take.
            os.close(self._lock_fd)
            self._lock_fd = None
            self._lock.unlink(missing_ok=True)

    def commit(self) -> None:
        """Writes the marker and moves the staging folder into place."""
        if self.done:
            return
        try:
            mark_output(self.staging, self.kind)
            # Checked again: the folder may have appeared or changed while we were writing
            # (another writer of the same output finished first).
            check_output(self.out, inputs=self._inputs, overwrite=self.overwrite)
        except BaseException:
            self.abort()
            raise
        old = None
        if self._target.exists():
            old = self._target.parent / f".{self._target.name}{_OLD_TAG}{os.getpid()}"
            if old.exists():
                shutil.rmtree(old)
            self._target.rename(old)
        self.staging.rename(self._target)
        self.done = True
        self._release()
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def abort(self) -> None:
        """Discards the staging folder (``out`` is left as it was)."""
        if not self.done:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.done = True
            self._release()

    def __enter__(self) -> AtomicDir:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` through a temporary sibling and :func:`os.replace`."""
    path = Path(path)
    if path.is_dir():
        raise UnsafeOutputError(f"{path} is a folder, expected a file path")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}{_TMP_TAG}", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Writes ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def strict_json_value(value: object) -> object:
    """``value`` with every non-finite float (NaN, ±inf) replaced by ``None``, recursively
    through dicts, lists and tuples: what strict JSON parsers accept (``json.dumps`` would
    write ``NaN``, which is not JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json_value(v) for v in value]
    return value


def atomic_write_json(path: str | Path, value: object) -> None:
    """Writes ``value`` as indented strict JSON (non-finite floats as ``null``, see
    :func:`strict_json_value`) to ``path`` atomically."""
    text = json.dumps(strict_json_value(value), indent=2, allow_nan=False)
    atomic_write_text(path, text + "\n")
