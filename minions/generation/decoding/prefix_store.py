"""The evaluated prompt prefix on disk, so that a new process evaluates only the task.

The system prompt and the shots are the same on every call; their evaluated state (llama.cpp's KV
cells of the sequence, the transformers backend's KV cache) is written once under
:func:`minions.generation.models.cache_dir` and read back by later processes. A file is found by the
hash of its key (the model file's identity: path, size and modification time; the prefix's tokens;
the library versions; the backend's settings) and trusted only when everything checks:

* the magic line and the format version;
* the key stored in the header equals the key asked for (a stale file is never used);
* the payload's length and SHA-256 equal those in the header (a truncated or corrupt file is
  never used).

A file that fails a check is removed and the prefix is evaluated again and rewritten. Writes go
to a temporary file in the same folder and are renamed into place, so a reader never sees half
a file, and a failed write (full disk, read-only cache) only costs the next process the prompt's
evaluation.

**Size cap.** The folder is kept under ``max_bytes`` (default ``$MINIONS_PREFIX_CACHE_MB``
megabytes, else :data:`DEFAULT_CAP_MB`; 0: no cap): after each write the least recently used
files go, oldest first, until the rest fit. A file's modification time is its last use: a read
that trusts it touches it. The file just written is always kept, even when it alone is over the
cap. Pruning is best effort: files another process removes or is writing are skipped.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import struct
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ...core.errors import ConfigError

MAGIC = b"MINIONS-PREFIX\n"
FORMAT = 1
_LEN = struct.Struct("<I")
DEFAULT_CAP_MB = 512
"""The store's default size cap in megabytes (a prefix file is 5 to 40 MB)."""
CAP_ENV = "MINIONS_PREFIX_CACHE_MB"
SUFFIX = ".bin"


def file_identity(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A model file's identity: resolved path, size and modification time (ns)."""
    p = Path(path).resolve()
    st = p.stat()
    return {"path": str(p), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def dir_identity(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A model directory's identity: the identity of each file directly inside it."""
    root = Path(path).resolve()
    files = sorted(f for f in root.iterdir() if f.is_file())
    return {
        "path": str(root),
        "files": [[f.name, f.stat().st_size, f.stat().st_mtime_ns] for f in files],
    }


class PrefixStore:
    """Evaluated prompt prefixes as checked files in ``root`` (one file per key)."""

    def __init__(
        self, root: str | os.PathLike[str] | None = None, *, max_bytes: int | None = None
    ) -> None:
        """``max_bytes``: the size cap (None: ``$MINIONS_PREFIX_CACHE_MB`` megabytes, else
        :data:`DEFAULT_CAP_MB`; 0: no cap)."""
        if root is None:
            from ..models import cache_dir

            root = cache_dir() / "prefix"
        self.root = Path(root)
        self.max_bytes = default_cap() if max_bytes is None else max_bytes
        if self.max_bytes < 0:
            raise ConfigError(f"max_bytes must be >= 0 (0: no cap), got {self.max_bytes}")
        self.rebuilt = 0
        """Files found but not trusted (stale or corrupt) since this store was made."""
        self.pruned = 0
        """Files removed to keep the folder under the cap since this store was made."""

    @staticmethod
    def _canonical(key: Mapping[str, Any]) -> str:
        return json.dumps(key, sort_keys=True, separators=(",", ":"))

    def path(self, key: Mapping[str, Any]) -> Path:
        digest = hashlib.sha256(self._canonical(key).encode()).hexdigest()[:32]
        return self.root / f"{key.get('kind', 'prefix')}-{digest}{SUFFIX}"

    def load(self, key: Mapping[str, Any]) -> bytes | None:
        """The payload stored for ``key``, or None (absent, stale or corrupt: then removed)."""
        path = self.path(key)
        try:
            data = path.read_bytes()
        except OSError:
            return None
        payload = self._check(data, key)
        if payload is None:
            self.rebuilt += 1
            path.unlink(missing_ok=True)
            return None
        with contextlib.suppress(OSError):  # used now: the last file the cap removes
            os.utime(path)
        return payload

    def _check(self, data: bytes, key: Mapping[str, Any]) -> bytes | None:
        if not data.startswith(MAGIC):
            return None
        at = len(MAGIC)
        if len(data) < at + _LEN.size:
            return None
        (n,) = _LEN.unpack_from(data, at)
        at += _LEN.size
        try:
            header = json.loads(data[at : at + n].decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            return None
        if self._canonical(header.get("key", {})) != self._canonical(key):
            return None
        payload = data[at + n :]
        if len(payload) != header.get("length"):
            return None
        if hashlib.sha256(payload).hexdigest() != header.get("sha256"):
            return None
        return payload

    def save(self, key: Mapping[str, Any], payload: bytes) -> bool:
        """Write ``payload`` for ``key`` atomically; False when the cache cannot be written."""
        header = json.dumps(
            {
                "format": FORMAT,
                "key": dict(key),
                "length": len(payload),
                "sha256": hashlib.sha256(payload).hexdigest(),
            },
            sort_keys=True,
        ).encode()
        path = self.path(key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".part", dir=path.parent)
        except OSError:
            return False
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(MAGIC)
                f.write(_LEN.pack(len(header)))
                f.write(header)
                f.write(payload)
            os.replace(tmp, path)
        except OSError:
            return False
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        self.prune(keep=path)
        return True

    def prune(self, *, keep: Path | None = None) -> int:
        """Remove the least recently used files until the folder fits :attr:`max_bytes`
        (``keep`` stays whatever its size); returns how many went."""
        if not self.max_bytes:
            return 0
        files: list[tuple[int, int, Path]] = []  # (last use, size, path)
        try:
            for p in self.root.glob(f"*{SUFFIX}"):
                with contextlib.suppress(OSError):  # gone meanwhile
                    st = p.stat()
                    files.append((st.st_mtime_ns, st.st_size, p))
        except OSError:
            return 0
        total = sum(size for _, size, _ in files)
        removed = 0
        for _, size, p in sorted(files, key=lambda f: (f[0], f[2].name)):
            if total <= self.max_bytes:
                break
            if p == keep:
                continue
            try:
                p.unlink()
            except FileNotFoundError:  # another process pruned it
                pass
            except OSError:
                continue
            total -= size
            removed += 1
        self.pruned += removed
        return removed


def default_cap() -> int:
    """The size cap in bytes: ``$MINIONS_PREFIX_CACHE_MB`` megabytes, else
    :data:`DEFAULT_CAP_MB`; 0: no cap."""
    text = os.environ.get(CAP_ENV, "").strip()
    if not text:
        return DEFAULT_CAP_MB * 1024 * 1024
    try:
        mb = float(text)
    except ValueError:
        mb = -1.0
    if not mb >= 0:  # also NaN
        raise ConfigError(f"{CAP_ENV} must be a size in megabytes >= 0 (0: no cap), got {text!r}")
    return int(mb * 1024 * 1024)
