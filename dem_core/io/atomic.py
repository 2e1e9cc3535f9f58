"""Atomic file replacement shared by the writers of :mod:`dem_core.io`.

Contract
--------
A file is written to ``path + ".tmp-<pid>"`` in the folder of ``path`` and
moved over ``path`` with :func:`os.replace` only once it is complete, so a
reader (ParaView, a restart) sees either the previous file or the new one,
never a partial one. If writing fails, the temporary file is removed and the
previous file at ``path`` is left untouched.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator


def temporary_path(path: str | os.PathLike) -> str:
    """Name of the temporary file used while writing `path`.

    Parameters
    ----------
    path : str or os.PathLike
        Final file name.

    Returns
    -------
    str
        ``path + ".tmp-<pid>"``, in the same folder as `path` so that
        :func:`os.replace` is an atomic rename on the same file system.
    """
    return f"{os.fspath(path)}.tmp-{os.getpid()}"


def check_folder(path: str | os.PathLike) -> str:
    """Return `path` as a string after checking that its folder exists.

    Raises
    ------
    FileNotFoundError
        Naming the folder, if it does not exist.
    NotADirectoryError
        Naming the folder, if it is not a directory.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.exists(folder):
        raise FileNotFoundError(f"cannot write {path!r}: folder {folder!r} does not exist")
    if not os.path.isdir(folder):
        raise NotADirectoryError(f"cannot write {path!r}: {folder!r} is not a folder")
    return path


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, fsync: bool = False) -> Iterator[str]:
    """Context manager yielding a temporary file name that replaces `path` on success.

    Parameters
    ----------
    path : str or os.PathLike
        Final file name; its folder must exist.
    fsync : bool, optional
        Flush the temporary file to disk before the rename, so that the new
        file also survives a power cut (slower; used for checkpoints).

    Yields
    ------
    str
        Name of the temporary file to write; the writer must close it before
        the ``with`` block ends.

    Raises
    ------
    FileNotFoundError
        If the folder of `path` does not exist.

    Examples
    --------
    >>> with atomic_write("out.txt") as tmp:          # doctest: +SKIP
    ...     with open(tmp, "w") as f:
    ...         f.write("complete or absent")
    """
    path = check_folder(path)
    tmp = temporary_path(path)
    try:
        yield tmp
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise
