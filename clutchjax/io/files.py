"""Parameter files (TOML and JSON), pressure profile files (JSON) and atomic writes.

A parameter file has one table per subsystem (``[engine]``, ``[shafts]``, ``[clutch]``,
``[fan]``) with the field names of :mod:`clutchjax.model.params`. A file may set only some
fields; the others keep their defaults. Unknown tables or keys, wrong types and invalid
values are errors that name the key.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import math
import os
import re
import secrets
import stat
import sys
import tempfile
import threading
import tomllib
from functools import partial
from pathlib import Path

from ..model.params import RENAMED_KEYS, SUBSYSTEMS, ParameterError, Params, default_params, validate
from ..model import pressure
from .input_log import note_input

__all__ = [
    "atomic_write",
    "check_output_file",
    "check_input_file",
    "json_ready",
    "params_to_dict",
    "params_from_dict",
    "load_params",
    "save_params",
    "dumps_toml",
    "atomic_write_text",
    "atomic_save_npz",
    "atomic_save_figure",
    "output_folder",
    "profile_to_dict",
    "profile_from_dict",
    "save_profile",
    "load_profile",
    "read_data_file",
    "data_file_format",
    "file_message",
    "remove_stale_temporaries",
    "rename_into_place",
    "track_inflight",
    "untrack_inflight",
]


def params_to_dict(params: Params) -> dict:
    """Nested plain-Python dict ``{subsystem: {field: value}}`` (floats and strings)."""
    out = {}
    for name in SUBSYSTEMS:
        sub = getattr(params, name)
        out[name] = {}
        for f in dataclasses.fields(sub):
            v = getattr(sub, f.name)
            if f.metadata.get("static"):
                out[name][f.name] = v
            elif f.metadata.get("table"):
                out[name][f.name] = [float(x) for x in v]
            else:
                out[name][f.name] = float(v)
    return out


def params_from_dict(data: dict, base: Params | None = None, *, source: str = "parameters") -> Params:
    """Build and validate a :class:`Params` from a nested dict, starting from ``base``
    (default: the built-in set). Raises :class:`ParameterError` on unknown keys, wrong types
    or invalid values."""
    base = base or default_params()
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected a table of subsystems ({', '.join(SUBSYSTEMS)}), got {type(data).__name__}")
    unknown = sorted(set(data) - set(SUBSYSTEMS))
    if unknown:
        raise ParameterError(f"{source}: unknown table [{unknown[0]}]; valid tables: {', '.join(SUBSYSTEMS)}")
    subs = {}
    for name, cls in SUBSYSTEMS.items():
        sub = getattr(base, name)
        table = data.get(name, {})
        if not isinstance(table, dict):
            raise ParameterError(f"{source}: [{name}] must be a table of fields, got {type(table).__name__}")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        updates = {}
        for key, value in table.items():
            if key not in fields:
                new = RENAMED_KEYS.get(f"{name}.{key}")
                if new:
                    raise ParameterError(f"{source}: {name}.{key} is now called {new} (same quantity and unit); rename the key in the file")
                raise ParameterError(f"{source}: unknown key {name}.{key}; valid keys: {', '.join(fields)}")
            if fields[key].metadata.get("static"):
                if not isinstance(value, str):
                    raise ParameterError(f"{source}: {name}.{key} = {value!r} must be a string, one of {', '.join(fields[key].metadata['choices'])}")
            elif fields[key].metadata.get("table"):
                if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
                    raise ParameterError(f"{source}: {name}.{key} = {value!r} must be a list of numbers")
                try:
                    value = tuple(float(v) for v in value)
                except OverflowError:
                    raise ParameterError(f"{source}: {name}.{key} holds a number too large to be a float") from None
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{source}: {name}.{key} = {value!r} must be a number")
            else:
                try:
                    value = float(value)
                except OverflowError:
                    raise ParameterError(f"{source}: {name}.{key} is too large to be a float") from None
            updates[key] = value
        subs[name] = dataclasses.replace(sub, **updates)
    return validate(Params(**subs))


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if math.isnan(v) or math.isinf(v):
        raise ParameterError(f"cannot write non-finite value {v} to TOML")
    return repr(float(v))


def dumps_toml(data: dict, comments: dict | None = None) -> str:
    """Serialise a two-level dict of numbers and strings as TOML (tomllib reads it back).
    ``comments`` maps ``"table.key"`` to a trailing comment."""
    comments = comments or {}
    lines = []
    for table, values in data.items():
        lines.append(f"[{table}]")
        for key, value in values.items():
            note = comments.get(f"{table}.{key}")
            lines.append(f"{key} = {_toml_value(value)}" + (f"  # {note}" if note else ""))
        lines.append("")
    return "\n".join(lines)


def _comments(params: Params) -> dict:
    out = {}
    for name in SUBSYSTEMS:
        for f in dataclasses.fields(getattr(params, name)):
            unit = f.metadata["unit"]
            out[f"{name}.{f.name}"] = (f"[{unit}] " if unit else "") + f"{f.metadata['doc']}; source: {f.metadata['source']}"
    return out


def params_to_toml(params: Params) -> str:
    """TOML text of a parameter set, each value commented with unit, meaning and source."""
    return dumps_toml(params_to_dict(params), _comments(params))


def params_to_json(params: Params) -> str:
    return json.dumps(params_to_dict(params), indent=2)


def load_params(path: str | os.PathLike) -> Params:
    """Read a parameter file (``.toml`` or ``.json``) over the defaults and validate it."""
    path = Path(path)
    fmt = data_file_format(path, "parameter file", ("json", "toml"), "use .toml or .json")
    data = read_data_file(path, "parameter file", fmt, needs=2)
    try:
        return params_from_dict(data, source=str(path))
    except ParameterError as e:
        raise ParameterError(file_message(str(e), str(path))) from None


# ---- reading a parameter or profile file: limits and checks --------------------------------

MAX_FILE_BYTES = 16 * 1024 * 1024  # a parameter file is about 3 KB, a profile file about 20 KB
MAX_NESTING = 32  # levels of tables and lists; a parameter file needs 2, a profile file 3
MAX_INT_DIGITS = 4300  # Python's own limit for int(str) (sys.get_int_max_str_digits() by default)
_MAX_MESSAGE = 1000  # characters of an error message (a value's repr can be megabytes long)


class _TooLarge:
    """What the JSON reader puts in place of an integer with too many digits."""

    __slots__ = ("digits",)

    def __init__(self, digits: int):
        self.digits = digits


class _DuplicateKeys(dict):
    """A JSON object that names a key more than once (the first repeated key is kept)."""

    duplicate = ""


def _json_int(flagged: list, text: str):
    digits = len(text) - (text[0] in "+-")
    if digits <= MAX_INT_DIGITS:
        try:
            return int(text)
        except ValueError:  # a lower limit set through PYTHONINTMAXSTRDIGITS
            pass
    flagged.append(text)
    return _TooLarge(digits)


def _json_object(flagged: list, pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            flagged.append(key)
            dup = _DuplicateKeys(pairs)
            dup.duplicate = key
            return dup
        out[key] = value
    return out


# the text a bracket inside cannot open or close a level: strings (and TOML comments); each
# alternative matches wherever it starts (an unterminated string runs to the end), so the
# scan is linear in the length of the text
_NOT_BRACKETS = {
    "json": re.compile(r'"[^"\\]*(?:\\[\s\S][^"\\]*)*"?'),
    "toml": re.compile(
        r'"""(?:[^\\]|\\[\s\S])*?(?:"""|\\?\Z)'
        r"|'''[\s\S]*?(?:'''|\Z)"
        r'|"(?:[^"\\\n]|\\.)*"?'
        r"|'[^'\n]*'?"
        r"|#[^\n]*"
    ),
}
_BRACKET_STEPS = bytes.maketrans(b"[{]}", b"\x01\x01\xff\xff")
_NOT_A_BRACKET = bytes(b for b in range(256) if b not in b"[{]}")  # (no byte of a multi-byte UTF-8 character is one)


def _bracket_depth(text: str, fmt: str) -> int:
    """How deep the brackets of ``text`` nest outside strings and comments (a cheap scan
    before parsing: the parsers recurse once per level)."""
    import numpy as np

    steps = _NOT_BRACKETS[fmt].sub("", text).encode("utf-8", "surrogatepass").translate(_BRACKET_STEPS, _NOT_A_BRACKET)
    if not steps:
        return 0
    steps = np.frombuffer(steps, dtype=np.int8)
    return int(np.cumsum(steps, dtype=np.int64).max())


def _key_path(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "the top level"


def _too_deep(label: str, kind: str, needs: int, where: str = "") -> str:
    return f"{label} is nested more than {MAX_NESTING} levels deep{where}; a {kind} needs {needs}"


def _check_tree(data, label: str, kind: str, needs: int) -> None:
    """Walk the parsed data (without recursion): too deep, an integer too large, a key
    given twice are errors that name the key."""
    stack = [(data, (), 1)]
    while stack:
        value, path, depth = stack.pop()
        if isinstance(value, _TooLarge):
            raise ParameterError(f"{label}: {_key_path(path)} is too large: an integer of {value.digits} digits (the limit is {MAX_INT_DIGITS} digits)")
        if isinstance(value, dict):
            items = list(value.items())
        elif isinstance(value, list):
            items = list(enumerate(value))
        else:
            continue
        if depth > MAX_NESTING:
            raise ParameterError(_too_deep(label, kind, needs, f" (at {_key_path(path)})"))
        if isinstance(value, _DuplicateKeys):
            raise ParameterError(f"{label}: duplicate key {_key_path((*path, value.duplicate))}; each key may appear only once")
        stack.extend((v, (*path, k), depth + 1) for k, v in reversed(items) if isinstance(v, (dict, list, _TooLarge)))


# an integer (not part of a float, a date or a bare key) in TOML text
_TOML_INT = re.compile(r"(?<![\w.])(?<![eE][+-])\d[\d_]*+(?![\w.:-])")
_TOML_MARK = "0.0e-031415926535"


def _toml_too_large(text: str):
    """Parse TOML text whose parse failed on an integer with too many digits, with each such
    integer replaced by a marker (``None`` if that does not parse either)."""
    limit = min(sys.get_int_max_str_digits() or MAX_INT_DIGITS, MAX_INT_DIGITS)
    found = []

    def mark(m):
        digits = len(m.group().replace("_", ""))
        if digits <= limit:
            return m.group()
        found.append(digits)
        return f"{_TOML_MARK}{len(found) - 1:06d}"

    marked = _TOML_INT.sub(mark, text)
    if not found:
        return None

    def parse_float(s):
        s = s.lstrip("+-")
        return _TooLarge(found[int(s[len(_TOML_MARK) :])]) if s.startswith(_TOML_MARK) else float(s)

    try:
        return tomllib.loads(marked, parse_float=parse_float)
    except (ValueError, RecursionError):
        return None


def file_message(message: str, name: str) -> str:
    """One line that names the file: control characters escaped, a long message shortened
    in the middle, the file's name in front where the message lacks it."""
    if name not in message:
        message = f"{name}: {message}"
    message = re.sub(r"[\x00-\x1f\x7f]", lambda m: repr(m.group())[1:-1], message)
    if len(message) > _MAX_MESSAGE:
        half = (_MAX_MESSAGE - 5) // 2
        message = f"{message[:half]} ... {message[-half:]}"
    return message


def data_file_format(path: Path, kind: str, formats=None, hint: str = "") -> str:
    """The format of the data file ``path`` (a ``kind``, e.g. "parameter file"): its
    extension, which must be one of ``formats`` (``hint`` says which, in the message), or
    ``json`` with ``formats`` None (any extension). A path that is not a file, or an
    unknown extension, is a one-line :class:`ParameterError` naming the file."""
    if not path.is_file():
        raise ParameterError(f"{kind} {str(path)!r} does not exist or is not a file")
    if formats is None:
        return "json"
    fmt = path.suffix.lower()[1:]
    if fmt not in formats:
        raise ParameterError(f"{kind} {str(path)!r}: unknown extension {path.suffix!r}; {hint}")
    return fmt


def check_input_file(path: str | os.PathLike, label: str, limit: int | None = None) -> os.stat_result:
    """The ``os.stat`` of ``path`` if it is a regular file (a symbolic link to one is
    followed) of at most ``limit`` bytes; else a :class:`ParameterError` that starts with
    ``label``, before the file is opened: a FIFO (whose reading would wait for a writer), a
    device (``/dev/zero`` never ends), a folder, a socket or a symbolic-link loop.
    ``FileNotFoundError`` passes through for the caller's own message."""
    try:
        st = Path(path).stat()
    except FileNotFoundError:
        raise
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise ParameterError(f"{label} is a loop of symbolic links") from None
        raise ParameterError(f"{label} cannot be read: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(f"{label} is {_kind_of(st.st_mode)}, not a regular file")
    if limit is not None and st.st_size > limit:
        raise ParameterError(f"{label} is {st.st_size} bytes ({st.st_size / 2**20:.1f} MiB); the limit is {limit // 2**20} MiB")
    return st


def read_data_file(path: Path, kind: str, fmt: str, needs: int):
    """The data in a ``json`` or ``toml`` file (the loaders of parameters, profiles,
    schedules and sensitivity ranges; :func:`data_file_format` checks the path first): at most :data:`MAX_FILE_BYTES`, UTF-8, nested at most
    :data:`MAX_NESTING` levels, no integer of more than :data:`MAX_INT_DIGITS` digits, no
    key twice. Every problem is a one-line :class:`ParameterError` that names the file."""
    label = f"{kind} {str(path)!r}"

    def fail(what: str):
        return ParameterError(file_message(what, str(path)))

    def too_big(size: str):
        return fail(f"{label} is {size}; the limit is {MAX_FILE_BYTES // 2**20} MiB (a {kind} is a few KB)")

    try:
        try:
            size = check_input_file(path, label).st_size
        except ParameterError as e:
            raise fail(str(e)) from None
        if size > MAX_FILE_BYTES:
            raise too_big(f"{size} bytes ({size / 2**20:.1f} MiB)")
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise fail(f"{label} cannot be read: {e.strerror or e}") from None
    if len(raw) > MAX_FILE_BYTES:  # it grew after the stat, or stat does not know its size
        raise too_big(f"more than {MAX_FILE_BYTES} bytes")
    note_input(path, kind, raw)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise fail(f"{label} is not UTF-8 text: {e}") from None
    if not text.strip():
        raise fail(f"{label} is empty")
    too_deep = fail(_too_deep(label, kind, needs))
    if _bracket_depth(text, fmt) > MAX_NESTING:
        raise too_deep
    try:
        if fmt == "json":
            flagged = []  # what the tree walk will find: with nothing there, it is not needed
            data = json.loads(text, parse_int=partial(_json_int, flagged), object_pairs_hook=partial(_json_object, flagged))
        else:
            flagged = [True]  # TOML nests through dotted keys and headers too: always walk
            try:
                data = tomllib.loads(text)
            except tomllib.TOMLDecodeError:
                raise
            except ValueError as e:  # int() refused an integer with too many digits
                data = _toml_too_large(text)
                if data is None:
                    raise fail(f"{label} is malformed: {e}") from None
    except RecursionError:
        raise too_deep from None
    except ParameterError:
        raise
    except ValueError as e:  # json.JSONDecodeError, tomllib.TOMLDecodeError
        raise fail(f"{label} is malformed: {e}") from None
    if flagged:
        try:
            _check_tree(data, label, kind, needs)
        except ParameterError as e:
            raise fail(str(e)) from None
    return data


def save_params(params: Params, path: str | os.PathLike) -> Path:
    """Write a parameter set as TOML or JSON (by extension), atomically."""
    path = Path(path)
    validate(params)
    if path.suffix.lower() == ".json":
        text = params_to_json(params)
    elif path.suffix.lower() == ".toml":
        text = params_to_toml(params)
    else:
        raise ParameterError(f"parameter file {str(path)!r}: unknown extension {path.suffix!r}; use .toml or .json")
    return atomic_write_text(path, text)


TMP_SUFFIX = ".clutchjax-tmp"  # every temporary file is ".<name>.<random>.clutchjax-tmp" beside its target


_TMP_CHARS = "abcdefghijklmnopqrstuvwxyz0123456789_"  # those of tempfile's names


def _create_temporary(path: Path) -> tuple[int, str]:
    """Create ``.<name>.<8 random characters>.clutchjax-tmp`` beside ``path`` (what
    ``tempfile.mkstemp`` would name it) and open it for writing. Unlike mkstemp (mode 0600)
    it is created with mode 0666 less the umask, as ``open()`` creates a file, so the file
    the rename leaves has the mode any other new file would have; the kernel applies the
    umask (or the folder's default ACL) when it creates the file: no need to read the umask."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    for _ in range(1000):
        tmp = os.path.join(path.parent, f".{path.name}.{''.join(secrets.choice(_TMP_CHARS) for _ in range(8))}{TMP_SUFFIX}")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary file name beside {str(path)!r}")


# What is being written now: temporary files and folders that a signal arriving mid-write
# must remove (clutchjax.cli's SIGINT watcher ends the process at once, without unwinding).
# The lock makes "create and register" and "rename into place and unregister" atomic with
# respect to that removal: the watcher never deletes what has just been renamed into place,
# and never pulls a temporary from under a rename.
_INFLIGHT: set = set()
_INFLIGHT_LOCK = threading.Lock()


def track_inflight(path: str | os.PathLike) -> None:
    """Register a temporary file or folder that is not yet renamed into place."""
    with _INFLIGHT_LOCK:
        _INFLIGHT.add(str(path))


def untrack_inflight(path: str | os.PathLike) -> None:
    with _INFLIGHT_LOCK:
        _INFLIGHT.discard(str(path))


def rename_into_place(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """``os.replace(tmp, path)`` and unregister ``tmp``, as one step for :func:`remove_inflight`."""
    with _INFLIGHT_LOCK:
        os.replace(tmp, path)
        _INFLIGHT.discard(str(tmp))


def remove_inflight() -> int:
    """Delete every registered temporary; returns how many were there. For a process that
    is about to end on a signal: it keeps the lock, so that the main thread stops at its
    next rename instead of finishing a write the removal has begun to undo."""
    import shutil

    _INFLIGHT_LOCK.acquire()
    removed = 0
    for p in list(_INFLIGHT):
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p, ignore_errors=True)
            removed += 1
        elif os.path.lexists(p):
            try:
                os.unlink(p)
                removed += 1
            except OSError:
                pass
        _INFLIGHT.discard(p)
    return removed


def _not_regular(path) -> str | None:
    """What ``path`` is when it exists and is not a regular file ("a FIFO", "a folder", ...;
    a symbolic link is not followed), else None; other ``OSError`` s pass through."""
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    return None if stat.S_ISREG(mode) else _kind_of(mode)


def _kind_of(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISLNK, "a symbolic link"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def check_output_file(path: str | os.PathLike, name: str = "path") -> Path:
    """``path`` as a :class:`Path` if a file can be written there by :func:`atomic_write`;
    else a :class:`~clutchjax.model.params.ParameterError` naming ``name`` and the path,
    before any work: the path exists and is not a regular file (a device, a FIFO, a socket,
    a folder or a symbolic link: the rename would replace it), its folder does not exist or
    cannot be written, or its name is too long for the file system once the temporary
    file's 24 characters are added."""
    path = Path(path)
    shown = os.fsdecode(path)
    try:
        kind = _not_regular(path)
    except OSError as e:
        raise ParameterError(f"{name} {shown!r} cannot be written: {e.strerror}") from None
    if kind:
        raise ParameterError(f"{name} {shown!r} is {kind}, not a regular file: give the name of a file to write")
    folder = path.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise ParameterError(f"{name} {shown!r}: the folder {os.fsdecode(folder)!r} {what}")
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        limit = 255
    longest = limit - len(f"..12345678{TMP_SUFFIX}".encode())
    if len(os.fsencode(path.name)) > longest:
        raise ParameterError(f"{name} {shown!r}: the file name is {len(os.fsencode(path.name))} bytes long, at most {longest} fit in this folder")
    # the surest test that the write can happen: create (and remove) its temporary file
    try:
        fd, tmp = _create_temporary(path)
    except OSError as e:
        raise ParameterError(f"{name} {shown!r}: no file can be created in the folder {os.fsdecode(folder)!r} ({e.strerror})") from None
    os.close(fd)
    os.unlink(tmp)
    return path


def atomic_write(path: str | os.PathLike, write) -> Path:
    """Call ``write(binary_file)`` on a temporary file in the target's folder, flush it to
    disk, then rename it over ``path``: a reader (or a rerun after a kill) sees the old
    file or the new one, never half of one. The temporary goes if anything fails. The
    file gets the mode ``open()`` would give a new file (0666 less the umask). A target
    that exists and is not a regular file (a device, a FIFO, a folder, a symbolic link) is
    refused (:func:`check_output_file`), never replaced."""
    path = Path(path)
    try:
        kind = _not_regular(path)
    except OSError:
        kind = None  # the write itself says what is wrong
    if kind:
        raise ParameterError(f"{os.fsdecode(path)!r} is {kind}, not a regular file: it is not replaced")
    with _INFLIGHT_LOCK:
        fd, tmp = _create_temporary(path)
        _INFLIGHT.add(tmp)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        rename_into_place(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        untrack_inflight(tmp)
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (a temporary file, then a rename)."""
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def atomic_save_npz(path: str | os.PathLike, **arrays) -> Path:
    """``numpy.savez`` to ``path`` atomically (a temporary file, then a rename)."""
    import numpy as np

    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


def atomic_save_figure(fig, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save a matplotlib figure as PNG to ``path`` atomically, then close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    try:
        return atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight"))
    finally:
        plt.close(fig)


def remove_stale_temporaries(folder: str | os.PathLike) -> int:
    """Delete the temporary files a killed run left in ``folder`` (never a finished file);
    returns how many. A resumed run calls this first."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    stale = [p for p in folder.glob(f".*{TMP_SUFFIX}") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return len(stale)


def output_folder(out, force: bool, prefix: str, exists_hint: str = "force=True writes into it", *, empty_ok: bool = False, option: str = "out") -> Path:
    """Check an output folder (named ``option`` in the messages): ``None`` means a new
    ``<prefix>-<time>`` folder; an existing folder needs ``force`` (with ``empty_ok``, only
    a non-empty one); a file, a missing parent or a read-only folder are errors
    (``exists_hint`` says how to use an existing one). Nothing is created here."""
    import time

    out = Path(out) if out else Path(f"{prefix}-{time.strftime('%Y%m%d-%H%M%S')}")
    if out.exists() and not out.is_dir():
        raise ParameterError(f"{option} {str(out)!r} exists and is not a folder")
    if out.exists() and not force:
        if not empty_ok:
            raise ParameterError(f"{option} {str(out)!r} already exists; {exists_hint}")
        if any(out.iterdir()):
            raise ParameterError(f"{option} {str(out)!r} already exists and is not empty; {exists_hint}")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise ParameterError(f"{option} {str(out)!r}: the parent folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise ParameterError(f"{option} {str(out)!r} is not writable")
    # the surest test that the folder (or what goes into it) can be created: do it once, and
    # remove it (a root process passes os.access everywhere, and /proc or /sys take nothing)
    where = out if out.exists() else parent
    try:
        probe = tempfile.mkdtemp(prefix=".clutchjax-probe-", dir=where)
    except OSError as e:
        raise ParameterError(f"{option} {str(out)!r}: nothing can be created in {str(where)!r} ({e.strerror})") from None
    os.rmdir(probe)
    return out


# ---- pressure profile files ---------------------------------------------------------------

PROFILE_FORMAT = "clutchjax-profile/1"

# family name -> (class name in clutchjax.model.pressure, {field: kind}); kind "array" (list of
# numbers), "number" or "number?" (a number or null).
_PROFILE_FIELDS = {
    "monotone": ("Monotone", {"increments": "array", "t_span_s": "number", "rate_limit_Pa_s": "number?"}),
    "bernstein": ("Bernstein", {"coefficients": "array", "t_span_s": "number"}),
    "tabulated": ("Tabulated", {"times_s": "array", "pressures_Pa": "array"}),
    "linear": ("Linear", {"rate_Pa_s": "number"}),
    "sigmoid": ("Sigmoid", {"rate_per_s": "number", "midpoint_s": "number"}),
    "exponential": ("Exponential", {"rate_per_s": "number"}),
    "quartic": ("Quartic", {"coef_Pa_s4": "number"}),
}


def profile_to_dict(profile, pressure_max_Pa=None, note: str = "", samples: int = 301, **extra) -> dict:
    """A JSON-ready description of ``profile`` (one of the families in
    :mod:`clutchjax.model.pressure` other than ``FunctionProfile``), with the curve sampled at
    ``samples`` times for readers that do not use clutchjax (``pressure_max_Pa`` given)."""
    import numpy as np

    found = [(fam, names) for fam, (cls_name, names) in _PROFILE_FIELDS.items() if type(profile) is getattr(pressure, cls_name)]
    if not found:
        raise ParameterError(f"cannot write a profile of type {type(profile).__name__} to a file")
    family, fields = found[0]
    out = {"format": PROFILE_FORMAT, "family": family}
    for name, kind in fields.items():
        value = getattr(profile, name)
        out[name] = None if value is None else (np.asarray(value, dtype=float).tolist() if kind == "array" else float(value))
    if pressure_max_Pa is not None:
        span = float(getattr(profile, "t_span_s", 0.0)) or 1.5
        t = np.linspace(0.0, max(3.0, span), samples)
        out["pressure_max_Pa"] = float(pressure_max_Pa)
        out["samples"] = {"time_s": t.tolist(), "pressure_Pa": np.asarray(pressure.pressure_Pa(profile, t, float(pressure_max_Pa), np)).tolist()}
    if note:
        out["note"] = note
    out.update(extra)
    return out


def _fits_float(v) -> bool:
    try:
        float(v)
    except OverflowError:
        return False
    return True


def profile_from_dict(data: dict, source: str = "profile"):
    """The profile a :func:`profile_to_dict` dictionary describes (validated; extra keys
    such as ``samples`` and ``note`` are ignored)."""
    import numpy as np

    if not isinstance(data, dict):
        raise ParameterError(f"{source}: a profile file must hold a JSON object, got {type(data).__name__}")
    family = data.get("family")
    if not isinstance(family, str) or family not in _PROFILE_FIELDS:
        raise ParameterError(f"{source}: 'family' = {family!r} must be one of {', '.join(_PROFILE_FIELDS)}")
    cls_name, fields = _PROFILE_FIELDS[family]
    kwargs = {}
    for name, kind in fields.items():
        if name not in data:
            if kind == "number?":
                continue
            raise ParameterError(f"{source}: profile family {family!r} needs the key {name!r}")
        value = data[name]
        if kind == "number?" and value is None:
            kwargs[name] = None
            continue
        if kind == "array":
            if not isinstance(value, list) or not value or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise ParameterError(f"{source}: {name!r} must be a non-empty list of numbers")
            try:
                value = np.asarray(value, dtype=float)
            except OverflowError:
                i = next(i for i, v in enumerate(value) if not _fits_float(v))
                raise ParameterError(f"{source}: {name!r}[{i}] is too large to be a float") from None
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"{source}: {name!r} = {value!r} must be a number")
            try:
                value = float(value)
            except OverflowError:
                raise ParameterError(f"{source}: {name!r} is too large to be a float") from None
        if not np.all(np.isfinite(value)):
            raise ParameterError(f"{source}: {name!r} must be finite")
        kwargs[name] = value
    if family == "monotone" and np.any(kwargs["increments"] < 0):
        # the class clips a negative increment to zero (what an optimiser's projection needs);
        # in a file it is a mistake: the curve would not be the one written down
        i = int(np.argmax(kwargs["increments"] < 0))
        raise ParameterError(f"{source}: 'increments'[{i}] = {kwargs['increments'][i]:g} is negative; a monotone profile needs increments >= 0")
    try:
        return getattr(pressure, cls_name)(**kwargs)
    except ParameterError as e:
        raise ParameterError(f"{source}: {e}") from None


def save_profile(profile, path: str | os.PathLike, pressure_max_Pa=None, note: str = "", **extra) -> Path:
    """Write ``profile`` to a JSON profile file, atomically."""
    return atomic_write_text(path, json.dumps(profile_to_dict(profile, pressure_max_Pa, note, **extra), indent=1) + "\n")


def load_profile(path: str | os.PathLike):
    """Read a JSON profile file written by :func:`save_profile` (or by hand)."""
    path = Path(path)
    data = read_data_file(path, "profile file", data_file_format(path, "profile file"), needs=3)
    try:
        return profile_from_dict(data, source=f"profile file {str(path)!r}")
    except ParameterError as e:
        raise ParameterError(file_message(str(e), str(path))) from None


def json_ready(x):
    """``x`` ready for ``json.dumps(..., allow_nan=False)``: dicts (keys as text), lists and
    tuples walked, NumPy scalars and arrays as Python numbers and lists, NaN and infinities
    as None (invalid JSON otherwise)."""
    import numpy as np

    if isinstance(x, dict):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x
