"""Atomic file output: write beside the target, then rename, so nothing is half-written."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from nbvplan.errors import InputError


def ensure_writable_dir(directory: str | os.PathLike, field: str = "out") -> Path:
    """Create ``directory`` (and parents) if needed and check that files can be written there.

    Raises
    ------
    InputError
        Naming the directory and ``field`` (the argument that gave it) when it cannot be
        created or written to.
    """
    path = Path(directory)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(str(path), field, f"cannot create the folder ({exc.strerror})") from None
    if not path.is_dir():
        raise InputError(str(path), field, "exists and is not a folder")
    try:
        with tempfile.NamedTemporaryFile(dir=path, prefix=".nbvplan-probe-"):
            pass
    except OSError as exc:
        raise InputError(str(path), field,
                         f"cannot write into the folder ({exc.strerror})") from None
    return path


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    On an exception the temporary file is removed and ``path`` keeps its old content.
    The temporary name keeps the target's suffix so that writers choosing a format by
    extension (matplotlib, trimesh) still work.
    """
    target = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.",
                                    suffix=f".tmp{target.suffix}")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        # mkstemp creates 0600; give the result the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~_current_umask())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))
