"""The ``clutchjax`` command: :func:`main` (parse, switch float64 and the compilation cache
on, run the command under :func:`~clutchjax.cli.errors.guarded`) and :func:`run`, the
console script, with the process-wide behaviour of a command line tool (SIGINT, SIGPIPE,
one-line warnings)."""

from __future__ import annotations

import os
import signal
import sys
import threading

from .commands import COMMANDS, NO_MODEL, build_parser
from .common import enable_cache, enable_x64, hold_notes, print_note, release_notes
from .errors import guarded, interrupt_note
from .parser import UsageError

__all__ = ["main", "run", "command_name"]


def command_name(argv) -> str:
    """The command of a ``clutchjax`` command line: its first word that is not an option
    (``--no-cache`` may come before it)."""
    return next((a for a in argv if not a.startswith("-")), "")


def _prog(argv) -> str:
    """``clutchjax <command>`` for a known command in ``argv``, else ``clutchjax``: the prefix
    of every error line (``clutchjax <command>: error: <message>``)."""
    command = command_name(argv)
    return f"clutchjax {command}" if command in COMMANDS else "clutchjax"


def main(argv=None, defaults=None) -> int:
    """Run ``clutchjax`` with the arguments ``argv`` (default: ``sys.argv[1:]``) in this
    process; returns the exit status (0, 1 for a failed self-check, 2 for bad input, 130
    for an interrupt). ``defaults`` (command -> {option dest: value}) replaces option
    defaults (see :func:`~clutchjax.cli.commands.build_parser`). float64 is switched on here, once, after the
    arguments are parsed and before any command runs, and so is the persistent compilation
    cache (:func:`~clutchjax.cli.common.enable_cache`) for every command that runs the model, unless ``--no-cache``.
    Every bad input, of the parser or of the command, is one line ``clutchjax <command>:
    error: <message>``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    prog = _prog(argv)

    def dispatch():
        _check_utf8(argv, prog)
        try:
            args = build_parser(defaults).parse_args(argv)
        except UsageError as e:  # the top-level parser's own (unrecognized arguments) under the command's name too
            text = str(e)
            if prog != "clutchjax" and text.startswith("clutchjax: error: "):
                text = f"{prog}: error: " + text[len("clutchjax: error: ") :]
            raise UsageError(text) from None
        args.argv = list(argv)
        x64_before = enable_x64()
        runs_model = args.command not in NO_MODEL  # no x64 switch needed, no compilation cache and not getattr(args, "print_example", False)
        if runs_model and not args.no_cache:
            enable_cache()
        hold_notes()
        try:
            code = COMMANDS["doctor"].run(args, x64_before) if args.command == "doctor" else COMMANDS[args.command].run(args)
        except BaseException:
            release_notes(keep=False)  # refused or interrupted: its error line comes alone
            raise
        release_notes()
        return code

    return guarded(dispatch, prog, interrupt_note(command_name(argv)))


def _check_utf8(argv, prog) -> None:
    """Every argument UTF-8 text: a file name of other bytes (which Python carries as
    surrogate escapes) could be opened, but not written into the UTF-8 files and JSON that
    record a run, so it is refused first, naming its bytes."""
    for i, a in enumerate(argv):
        try:
            a.encode("utf-8")
        except UnicodeEncodeError as e:
            raw = os.fsencode(a)
            shown = raw.decode("utf-8", "backslashreplace")
            option = f"{argv[i - 1]} " if i and argv[i - 1].startswith("--") and "=" not in argv[i - 1] else ""
            byte = raw[len(a[: e.start].encode("utf-8", "surrogateescape"))]
            raise UsageError(
                f"{prog}: error: {option}'{shown}' is not UTF-8 text (the byte 0x{byte:02x}); clutchjax takes file and folder names in UTF-8: rename it"
            ) from None


def _wait_for_sigint(note):
    """The SIGINT watcher: a thread of its own, so that Ctrl-C is honoured at once even
    while the main thread is inside XLA (compiling or running), where a Python signal
    handler would wait for the call to return, and where unwinding the interpreter around
    a running compilation crashed (exit 139). It removes the temporary files and folders
    of writes in progress, prints one line and ends the process with status 130."""
    signal.sigwait({signal.SIGINT})
    try:
        files = sys.modules.get("clutchjax.io.files")  # not loaded: nothing is being written (and no import to wait for)
        if files is not None:
            files.remove_inflight()
    except Exception:  # noqa: BLE001 - exiting regardless; a leftover temporary is removed by the next run
        pass
    try:
        os.write(2, (note + "\n").encode())
    finally:
        os._exit(130)


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """``warnings.showwarning`` of the command: each warning one line on stderr."""
    text = str(message)
    if "persistent compilation cache" in text:  # JAX's, on an entry it cannot read (cut short by a crash) or write
        from ..io.compile_cache import cache_dir

        text += f" (compiled afresh; the cache folder {cache_dir()} is safe to delete, --no-cache runs without it)"
    print_note(f"clutchjax: warning: {text}".replace("\n", " "))


def run() -> None:
    """The ``clutchjax`` command: :func:`main` with the process-wide behaviour of a command
    line tool, which the library never sets on import. SIGINT at any moment ends with one
    line and exit status 130; a closed stdout (``clutchjax params | head -1``) ends quietly
    (the default SIGPIPE action); warnings are one line each."""
    import warnings

    argv = sys.argv[1:]
    note = interrupt_note(command_name(argv))
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    # Blocked in this thread before any other starts (XLA's threads inherit the mask), so
    # that only the watcher receives it.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    threading.Thread(target=_wait_for_sigint, args=(note,), name="clutchjax-sigint", daemon=True).start()
    warnings.showwarning = _one_line_warning
    code = main(argv)
    sys.stdout.flush()
    sys.exit(code)


if __name__ == "__main__":
    run()
