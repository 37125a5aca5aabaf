"""Content hashes: what a cached experiment cell depends on.

A cell's key hashes the *bytes* of its inputs (the sequence folder, the model file), not their
paths, so a moved suite keeps its cache and an edited frame invalidates it; plus the engine's
fingerprint (the compiled extension's bytes) and srvo's version, so a rebuilt odometry never
reuses results of the old one.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

__all__ = ["engine_fingerprint", "file_digest", "folder_digest", "key_of"]

_SKIP = {".srvo-output"}  # srvo's marker records the version that wrote it, not content
_CHUNK = 1 << 20


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as handle:
        while chunk := handle.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


@lru_cache(maxsize=256)
def _folder_digest(root: Path, stamp: tuple[tuple[str, int, int], ...]) -> str:
    h = hashlib.sha256()
    for rel, _, _ in stamp:
        h.update(rel.encode() + b"\0")
        h.update(file_digest(root / rel).encode())
    return h.hexdigest()


def folder_digest(root: str | Path) -> str:
    """SHA-256 over every file of a folder (relative names and bytes, sorted), srvo's marker
    excluded. Memoised per process on (name, size, mtime) of the files."""
    base = Path(root).resolve()
    if not base.is_dir():
        raise FileNotFoundError(f"sequence folder not found: {root}")
    stamp = tuple(
        (p.relative_to(base).as_posix(), p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(base.rglob("*"))
        if p.is_file() and p.name not in _SKIP
    )
    return _folder_digest(base, stamp)


@lru_cache(maxsize=1)
def engine_fingerprint() -> str:
    """srvo's version and the SHA-256 of the compiled extension (the odometry)."""
    from srvo import __version__, _srvo

    return f"{__version__}:{file_digest(_srvo.__file__ or '')[:16]}"


def key_of(record: dict[str, Any]) -> str:
    """The key of a JSON-ready record: SHA-256 of its canonical JSON (hex, 24 characters)."""
    text = json.dumps(record, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:24]
