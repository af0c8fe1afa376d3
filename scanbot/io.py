"""Files on disk, one way each: atomic writes, output-directory claims, content digests and the
user cache directory.

Every output is written to a hidden temporary name beside its final one and renamed when
complete, so a crash never leaves a file (or folder) that looks finished.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from scanbot.errors import OutputError

DIGEST_CHARS = 16


def digest(obj, *, default=None) -> str:
    """Short SHA-256 of ``obj`` as canonical JSON (sorted keys): the key of every fingerprint
    and cache in scanbot. ``default`` is passed to json.dumps for non-JSON values."""
    blob = json.dumps(obj, sort_keys=True, default=default).encode()
    return hashlib.sha256(blob).hexdigest()[:DIGEST_CHARS]


def cache_dir() -> Path:
    """$SCANBOT_CACHE_DIR, else ~/.cache/scanbot: PPF tables, LINE-2D templates, calibrations."""
    return Path(os.environ.get("SCANBOT_CACHE_DIR", Path.home() / ".cache" / "scanbot"))


def temporary_path(path: Path, suffix: str = "") -> Path:
    """The hidden name beside ``path`` that its content is written to before the rename."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{threading.get_ident()}{suffix}")


@contextmanager
def atomic_path(path: Path, *, suffix: str = "") -> Iterator[Path]:
    """A temporary path to write ``path``'s content to; renamed onto ``path`` when the block
    completes, removed when it raises. ``suffix`` keeps an extension that writers need
    (``.ply``, ``.npz``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(path, suffix)
    try:
        yield tmp
    except BaseException:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        raise
    replace_path(tmp, path)


def replace_path(src: Path, dst: Path) -> None:
    """Move ``src`` (a file or a completed folder) onto ``dst``, replacing what is there."""
    if Path(dst).is_dir() and not Path(dst).is_symlink():
        old = temporary_path(Path(dst), ".old")
        os.replace(dst, old)
        os.replace(src, dst)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(src, dst)


def write_bytes(path: Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    return Path(path)


def write_text(path: Path, text: str) -> Path:
    return write_bytes(path, text.encode())


def write_json(path: Path, payload) -> Path:
    return write_text(path, json.dumps(payload, indent=1) + "\n")


def read_json(path: Path) -> dict | None:
    """A JSON object from ``path``, or None when it is missing, unreadable or not an object."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return data if isinstance(data, dict) else None


def claim_dir(out_dir: Path, *, owned: Iterable[str], what: str) -> None:
    """Refuse ``out_dir`` when it is a file or holds entries that are not ``owned`` (names a
    command writes there; hidden entries are ignored). A missing or empty folder is fine, and
    so is one that a previous run of the same command filled: it is reused."""
    out_dir = Path(out_dir)
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise OutputError(f"--out {out_dir} is a file, not a directory: choose another path")
    owned = set(owned)
    foreign = sorted(p.name for p in out_dir.iterdir() if p.name not in owned and not p.name.startswith("."))
    if foreign:
        raise OutputError(
            f"--out {out_dir} holds files that are not a {what}'s ({', '.join(foreign[:4])}): "
            "choose an empty or new directory"
        )


def claim_result_dir(out_dir: Path, *, marker: str, fingerprint: str, what: str) -> None:
    """Refuse ``out_dir`` unless it is missing, empty, or holds a result of the same fingerprint
    (its ``marker`` metadata file, e.g. scan.json), which is then replaced."""
    out_dir = Path(out_dir)
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise OutputError(f"--out {out_dir} is a file, not a directory: choose another path")
    if not any(out_dir.iterdir()):
        return
    if not (out_dir / marker).is_file():
        raise OutputError(
            f"--out {out_dir} is not empty and holds no {marker}: choose an empty or new directory"
        )
    check_same_result(out_dir / marker, fingerprint=fingerprint, what=what)


def check_same_result(meta_path: Path, *, fingerprint: str, what: str) -> None:
    """Refuse to replace a stored result (its metadata file) that was made from other settings."""
    existing = (read_json(meta_path) or {}).get("fingerprint")
    if existing != fingerprint:
        raise OutputError(
            f"--out {Path(meta_path).parent} already holds a different {what} (fingerprint {existing}, "
            f"this one is {fingerprint}): choose another --out or delete the directory"
        )
