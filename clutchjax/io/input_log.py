"""The input files a command reads, as it reads them: :func:`recording` collects, for the code
run inside it, every file read through the checked readers
(:func:`clutchjax.io.files.read_data_file`, :func:`clutchjax.io.state_files.load_state`),
nested files included (a profile named inside a targets file or a schedule is recorded as it
is read), each with the SHA-256 of the bytes read. :mod:`clutchjax.io.inputs` stores them
with a run's results and compares them on resuming."""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import os

__all__ = ["InputFiles", "recording", "note_input"]


class InputFiles(dict):
    """``{absolute path: (kind, sha256 hex)}`` of the files a run read, in the order read."""

    def describe(self, path: str) -> str:
        return f"the {self[path][0]} {path}"


_ACTIVE: contextvars.ContextVar[InputFiles | None] = contextvars.ContextVar("clutchjax_inputs", default=None)


@contextlib.contextmanager
def recording():
    """Collect the input files read inside the ``with`` block; yields the :class:`InputFiles`."""
    files = InputFiles()
    token = _ACTIVE.set(files)
    try:
        yield files
    finally:
        _ACTIVE.reset(token)


def note_input(path: str | os.PathLike, kind: str, data: bytes) -> None:
    """Record that ``data`` was read from ``path`` as a ``kind`` (a no-op outside :func:`recording`)."""
    files = _ACTIVE.get()
    if files is not None:
        files[os.path.abspath(os.fspath(path))] = (kind, hashlib.sha256(data).hexdigest())
