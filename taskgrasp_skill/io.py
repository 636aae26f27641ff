"""File helpers: atomic writes (nothing half-written ever replaces a good file) and the package cache."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same folder and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes the file private (0600); a written file is not
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Atomic write of UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"))


def cache_dir() -> Path:
    """Where generated model files live: $TASKGRASP_CACHE, else a folder in the system temp dir."""
    return Path(os.environ.get("TASKGRASP_CACHE", Path(tempfile.gettempdir()) / "taskgrasp_skill"))


def cached_file(kind: str, stem: str, text: str, suffix: str = ".xml") -> str:
    """Path of a generated file named by its content hash, written once (loaders that need files: robosuite)."""
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = cache_dir() / kind / f"{stem}_{digest}{suffix}"
    if not path.exists():
        atomic_write_text(path, text)
    return str(path)
