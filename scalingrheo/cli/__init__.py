"""The ``scalingrheo`` command: one subcommand per module in :data:`COMMANDS`.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``func(args) -> int`` as the parser default. ``register`` imports only the standard library and
:mod:`scalingrheo.cli.options`: the numerical libraries are imported by the command functions, so
that ``scalingrheo --help`` answers at once.

Errors end in one line on stderr (see :func:`main`):

* exit 2 for what the user can fix: a bad option (argparse, checked by the ``type=`` functions of
  :mod:`scalingrheo.cli.options`), a bad file or dataset (:class:`ValueError`, including the
  schema and import errors of :mod:`data_schema.errors`), a missing, unreadable or unwritable
  path, a full or read-only disk;
* exit 130 on Ctrl-C;
* exit 141 when the reader of the output goes away (``scalingrheo info x.nc | head``), silently,
  as other Unix tools do;
* exit 1 for an internal error (a bug): one line saying so, the traceback in a log file.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import os
import re
import sys
import tempfile
import traceback
import warnings

# Modules of scalingrheo.cli, each contributing one or more subcommands.
COMMANDS: tuple[str, ...] = (
    "scalingrheo.cli.info",
    "scalingrheo.cli.importing",
    "scalingrheo.cli.sweeping",
    "scalingrheo.cli.fitting",
    "scalingrheo.cli.comparing",
    "scalingrheo.cli.simulate",
    "scalingrheo.cli.demo",
)

#: OS errors the user causes and can fix: a path that is missing, not a directory or not allowed,
#: a full or read-only disk, too long a name.
USER_OS_ERRORS = frozenset({
    errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.EACCES, errno.EPERM, errno.ENOSPC,
    errno.EDQUOT, errno.EROFS, errno.ENAMETOOLONG, errno.ELOOP, errno.EFBIG,
})

#: Exit codes of :func:`main`.
EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_PIPE = 0, 1, 2, 130, 141


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (the usage is one ``--help`` away)."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (imports no numerical library)."""
    parser = _Parser(
        prog="scalingrheo",
        description="Scaling collapse, phase diagrams and simulations of shear-thickening suspensions.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def one_line(err: BaseException) -> str:
    """An exception's message on one line: a list of problems is joined with "; ", an OS error
    names its path (the target of a failed atomic write, not its temporary)."""
    if isinstance(err, OSError) and err.filename is not None and err.strerror:
        target = _written_through(str(err.filename))
        if target is not None:  # a failed atomic write: name what was being written
            where = f"writing {err.filename2 if err.filename2 is not None else target}"
        else:
            where = f"{err.filename}" + (f" -> {err.filename2}" if err.filename2 is not None else "")
        if isinstance(err, FileExistsError) and os.path.isfile(err.filename):
            # what mkdir says for an output path under a file
            return f"{where}: is a file, not a directory"
        # h5py puts the whole HDF5 error stack into strerror; the errno says it in a few words
        reason = os.strerror(err.errno) if err.errno and "filename = '" in err.strerror else err.strerror
        return f"{where}: {reason}"
    if isinstance(err, OSError) and err.errno in USER_OS_ERRORS:
        # h5py's message is one long line of the HDF5 error stack; the file is in it as filename = '...'
        named = re.search(r"filename = '([^']+)'", str(err))
        if named:
            target = _written_through(named.group(1))
            return f"writing {target}: {os.strerror(err.errno)}" if target else f"{named.group(1)}: {os.strerror(err.errno)}"
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    if not lines:
        return type(err).__name__
    head, items = lines[0], [line.removeprefix("- ") for line in lines[1:]]
    return head + (" " + "; ".join(items) if items else "")


def _written_through(path: str) -> str | None:
    # data_schema.io.atomic_write_bytes writes NAME through the temporary .NAME.<pid>.<8 hex>.tmp beside it:
    # NAME, or None for another path
    head, tail = os.path.split(path)
    match = re.fullmatch(r"\.(.+)\.\d+\.[0-9a-f]{8}\.tmp", tail)
    return os.path.join(head, match.group(1)) if match else None


def is_user_error(err: BaseException) -> bool:
    """Whether the user caused ``err`` and can fix it (bad input, bad path, full or read-only disk)."""
    if isinstance(err, (ValueError, FileNotFoundError, FileExistsError, PermissionError, IsADirectoryError,
                        NotADirectoryError)):
        return True
    return isinstance(err, OSError) and err.errno in USER_OS_ERRORS


def _plain_warning(message, category, filename, lineno, file=None, line=None):
    # A warning is a sentence for the user, not a source location.
    print(f"warning: {message}", file=sys.stderr if file is None else file)


class _StandardOutput:
    """sys.stdout whose write errors (a full disk under ``> FILE``) name "standard output"."""

    def __init__(self, stream):
        self._stream = stream

    def _named(self, call, *args):
        try:
            return call(*args)
        except BrokenPipeError:
            raise
        except OSError as err:
            raise OSError(err.errno, err.strerror, "standard output") from None

    def write(self, text: str) -> int:
        return self._named(self._stream.write, text)

    def flush(self) -> None:
        self._named(self._stream.flush)

    def __getattr__(self, name):
        return getattr(self._stream, name)

    @classmethod
    @contextlib.contextmanager
    def installed(cls):
        saved = sys.stdout
        sys.stdout = cls(saved)
        try:
            yield
        finally:
            sys.stdout = saved


def _silence_stdout() -> None:
    # The reader is gone: point stdout at /dev/null, so that the interpreter's last flush is quiet.
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout without a file descriptor (captured in tests)
        pass


def _log_internal_error(err: BaseException, argv: list[str]) -> str:
    path = os.path.join(tempfile.gettempdir(), f"scalingrheo-{os.getpid()}.log")
    try:
        with open(path, "a", encoding="utf-8") as log:
            log.write("scalingrheo " + " ".join(argv) + "\n")
            log.write("".join(traceback.format_exception(err)))
    except OSError:
        return "(not written: the temporary directory is not writable)"
    return path


def main(argv: list[str] | None = None) -> int:
    """Run ``scalingrheo ARGV`` and return the exit code (see the module docstring).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``scalingrheo`` (default ``sys.argv[1:]``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, or an option error already printed on one line
        if stop.code is None:
            return EXIT_OK
        return stop.code if isinstance(stop.code, int) else EXIT_USAGE
    name = f"scalingrheo {args.command}" + (f" {args.kind}" if args.command == "import" else "")
    try:
        with warnings.catch_warnings(), _StandardOutput.installed():
            warnings.showwarning = _plain_warning
            code = int(args.func(args) or 0)
            sys.stdout.flush()  # a closed pipe or a full disk shows here, not in the interpreter's last flush
        return code
    except KeyboardInterrupt:
        print(f"{name}: interrupted; finished work is kept", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_PIPE
    except Exception as err:  # noqa: BLE001 -- every error ends in one line
        if is_user_error(err):
            # Our errors carry the file, line or variable; a traceback would hide that.
            print(f"{name}: error: {one_line(err)}", file=sys.stderr)
            return EXIT_USAGE
        log = _log_internal_error(err, argv)
        print(f"{name}: internal error {type(err).__name__}: {one_line(err)} (a bug): the traceback is in {log}",
              file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
