"""The input files of a run, by content, stored with its results: which files a command read
(parameters, profiles, schedules, targets with the profile files they name, uncertainty,
ranges, controller, posterior and state files) and the SHA-256 of the bytes it read
(collected by :func:`clutchjax.io.input_log.recording`), so that a stored run is continued
only with the very files it began with. :func:`save_inputs` writes them into a run's folder
as ``inputs.json`` (format :data:`INPUTS_FORMAT`), and :func:`changed_input` compares a
folder's record with the files of this run and says, in one line, which file differs.

A record of stored results already holds the parsed contents of these files (their
values enter its identity, :func:`clutchjax.io.store.identity`); this module adds the
files themselves, so that an edit is named by file and never resumed into.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from .files import atomic_write_text, check_input_file, read_data_file
from .input_log import InputFiles

__all__ = ["INPUTS_FILE", "INPUTS_FORMAT", "save_inputs", "changed_input"]

INPUTS_FILE = "inputs.json"
INPUTS_FORMAT = "clutchjax-inputs/1"
_MAX_BYTES = 4 * 2**20  # a record of a few files is about a kilobyte
_SHA = re.compile(r"[0-9a-f]{64}")


def save_inputs(folder: str | os.PathLike, files: InputFiles) -> Path:
    """Write ``files`` into ``folder/inputs.json``, atomically."""
    data = {"format": INPUTS_FORMAT, "files": [{"path": p, "kind": k, "sha256": h} for p, (k, h) in files.items()]}
    return atomic_write_text(Path(folder) / INPUTS_FILE, json.dumps(data, indent=1) + "\n")


def _stored(path: Path) -> InputFiles | str:
    """The files of a folder's ``inputs.json``, or why it cannot be used (one phrase)."""
    try:
        check_input_file(path, "it", _MAX_BYTES)  # tighter than the checked reader's own size limit
        data = read_data_file(path, "inputs record", "json", needs=3)
    except (OSError, ValueError) as e:  # ParameterError is a ValueError
        return f"is unreadable ({str(e).splitlines()[0][:120] if str(e) else type(e).__name__})"
    entries = data.get("files") if isinstance(data, dict) else None
    if not isinstance(data, dict) or data.get("format") != INPUTS_FORMAT or not isinstance(entries, list):
        return f"is not a {INPUTS_FORMAT} record"
    files = InputFiles()
    for e in entries:
        ok = isinstance(e, dict) and all(isinstance(e.get(k), str) for k in ("path", "kind", "sha256"))
        if not ok or not _SHA.fullmatch(e["sha256"]) or not os.path.isabs(e["path"]):
            return "holds an entry that is not a file's path, kind and SHA-256"
        files[e["path"]] = (e["kind"], e["sha256"])
    return files


def changed_input(folder: str | os.PathLike, files: InputFiles) -> str | None:
    """Why the run stored in ``folder`` did not read the same input files as this one (one
    phrase naming the first file that differs, or the record that cannot be read), or None
    when they are the same or the folder holds no record of them (a run that stored nothing
    yet, or one written before this record existed: its results' identities still decide)."""
    path = Path(folder) / INPUTS_FILE
    if not path.exists() and not path.is_symlink():
        return None
    stored = _stored(path)
    if isinstance(stored, str):
        return f"{path} {stored}"
    for p, (kind, sha) in files.items():
        if p not in stored:
            return f"{files.describe(p)} was not an input of the run stored in {folder}"
        if stored[p][1] != sha:
            return f"{files.describe(p)} has changed since the run stored in {folder} read it"
    for p in stored:
        if p not in files:
            return f"the run stored in {folder} read {stored.describe(p)}, which this run does not"
    return None
