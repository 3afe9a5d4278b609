"""Atomic file writes: a file appears under its final name complete or not at all.

Every era-route writer goes through `atomic_path` (or `atomic_write`): the data is written
to a temporary file `.<name>.tmp-<pid>` in the target's directory (so the final
`os.replace` stays on one file system and is atomic), and that file is moved onto the
target only when writing succeeded. On any exception the temporary file is removed and
an existing target is left untouched.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_write", "temp_name"]


def temp_name(path: str | os.PathLike[str]) -> Path:
    """The temporary name used while writing `path`: `.<name>.tmp-<pid>` beside it."""
    p = Path(path)
    return p.with_name(f".{p.name}.tmp-{os.getpid()}")


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it is `os.replace`d onto `path`.

    The caller (or a library such as KLayout) writes the complete file to the yielded
    path. If the block raises, the temporary file is deleted and `path` is not touched.
    """
    target = Path(path)
    tmp = temp_name(target)
    try:
        if tmp.exists():  # a leftover of a crashed run of the same pid: start clean
            tmp.unlink()
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"{tmp}: the writer did not create the temporary file")
        os.replace(tmp, target)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise


def atomic_write(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write `data` (bytes, or str as UTF-8 with "\\n" line ends) atomically to `path`."""
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    target = Path(path)
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
    return target
