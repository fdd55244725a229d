"""The command line's error handling, shared by every entry point (the ``clutchjax`` command
and the scripts of the repository's ``optimize/`` studies): :func:`guarded` turns bad input
of any kind into one line on stderr and exit status 2, and an interrupt into the command's
note (:func:`interrupt_note`) and status 130."""

from __future__ import annotations

from .parser import ParserExit, UsageError, error_line

__all__ = ["guarded", "interrupt_note", "RESUME_FROM_CHECKPOINT", "RESUME_FROM_CHUNKS"]


RESUME_FROM_CHECKPOINT = "rerun the same command to resume from the last checkpoint"
RESUME_FROM_CHUNKS = "rerun with --resume to continue from the chunks already stored"
_INTERRUPT_NOTES = {
    "optimize": f"clutchjax optimize: interrupted ({RESUME_FROM_CHECKPOINT})",
    "calibrate": f"clutchjax calibrate: interrupted ({RESUME_FROM_CHECKPOINT})",
    "sweep": f"clutchjax: interrupted ({RESUME_FROM_CHUNKS})",
    "cycle": "clutchjax cycle: interrupted (rerun with --resume to continue after the phases already stored)",
    "sensitivity": f"clutchjax: interrupted ({RESUME_FROM_CHUNKS})",
}


def interrupt_note(command: str) -> str:
    """The one line an interrupted ``clutchjax <command>`` prints (how to continue, where
    the command can)."""
    return _INTERRUPT_NOTES.get(command, "clutchjax: interrupted")


def guarded(body, prog: str = "clutchjax", interrupted: str = "clutchjax: interrupted") -> int:
    """``body()`` (which returns an exit status) under the command line's error handling: a
    :class:`UsageError`, a :class:`~clutchjax.model.params.ParameterError` (bad input) or an
    ``OSError`` (a file that cannot be read or written) prints one line on stderr
    (``prog: error: ...``) and gives status 2; ``KeyboardInterrupt`` prints ``interrupted``
    and gives 130."""
    from ..model.params import ParameterError

    try:
        return body()
    except ParserExit as e:
        return e.code
    except UsageError as e:
        error_line(str(e))
        return 2
    except (ParameterError, OSError) as e:
        text = str(e)
        error_line(text if text.startswith(prog) else f"{prog}: error: {text}")
        return 2
    except KeyboardInterrupt:
        error_line(interrupted)
        return 130
