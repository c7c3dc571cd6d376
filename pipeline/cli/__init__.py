"""The ``sunshade`` command line: a thin layer over the library.

``run(argv) -> int`` builds the parser, dispatches to the command module's
``run(args)``, and maps :class:`sunshade.errors.SunshadeError` subclasses to
their exit codes with a one-line message on stderr.  One module per
sub-command (:data:`COMMANDS`), each with ``add_parser(subparsers, *, name,
parents)`` and ``run(args) -> int``; a run imports only its own command's
module, and ``sunshade --help`` imports none of them.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import gc
import importlib
import os
import sys
import warnings
from typing import NamedTuple

from sunshade._version import __version__
from sunshade.concurrency import one_library_thread
from sunshade.errors import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    SunshadeError,
    one_line,
    printable,
)

__all__ = [
    "COMMANDS",
    "Command",
    "build_parser",
    "rejoin_negative_values",
    "run",
    "main",
]


class Command(NamedTuple):
    """A sub-command: the module with ``add_parser`` and ``run``, and its one-line summary."""

    module: str
    summary: str


#: Every sub-command, in the order ``sunshade --help`` lists them.
COMMANDS = {
    "solve": Command("sunshade.cli.solve", "infer the sun's solid angle from a lit/shadow pair or one photo"),
    "synth": Command("sunshade.cli.synth",
                     "write a synthetic lit/shadow pair or shadowed frame with its truth.json"),
    "lab": Command("sunshade.cli.lab", "the seed's radiometry exercises: closed form vs numerical integration"),
    "sky": Command("sunshade.cli.sky", "measure the sun and the sky (E_sun, E_sky, rho) from an HDR panorama"),
    "batch": Command("sunshade.cli.batch", "solve a folder, glob or manifest of photos into a table"),
    "summarize": Command("sunshade.cli.summarize", "statistics of a batch results file"),
    "preview": Command("sunshade.cli.preview",
                       "write a photo as solve sees it, on a pixel grid, to read --lit-roi/--shadow-roi from"),
    "pick": Command("sunshade.cli.pick", "write an offline page to drag the lit and shadow rectangles on"),
}


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so errors share one exit path."""

    def error(self, message):
        raise _ArgparseError(f"{self.prog}: {message} (see '{self.prog} --help')")


class _ArgparseError(Exception):
    pass


def _common() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show a traceback on errors")
    return common


def build_parser(only: str | None = None, *, full: bool = False) -> argparse.ArgumentParser:
    """The parser with one sub-command's options (``only``), every one's (``full``), or none.

    A run needs its own command's parser only, so ``sunshade solve`` imports
    just :mod:`sunshade.cli.solve`; without ``only`` or ``full`` each command
    is listed with its summary (``sunshade --help``) and no module is imported.
    """
    parser = _Parser(
        prog="sunshade",
        description="Sun and sky radiometry from photographs: the sun's solid angle "
                    "from how dark a shadow is, and the radiometry lab it comes from.",
        parents=[_common()],
    )
    parser.add_argument("--version", action="version", version=f"sunshade {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, command in COMMANDS.items():
        if full or name == only:
            importlib.import_module(command.module).add_parser(sub, name=name, parents=[_common()])
        else:
            sub.add_parser(name, help=command.summary, add_help=False)
    return parser


def _value_options(parser: argparse.ArgumentParser, command: str | None) -> tuple[set, set]:
    """(options that take exactly one value, every option string) of the parser and ``command``'s."""
    parsers = [parser]
    for action in parser._actions:  # argparse keeps its subparsers here; it has no public accessor
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            parsers.append(action.choices[command])
    takes_value, known = set(), set()
    for p in parsers:
        for action in p._actions:
            known.update(action.option_strings)
            if action.option_strings and action.nargs is None and action.type is not bool \
                    and not isinstance(action, (argparse._StoreConstAction, argparse._CountAction,
                                                argparse._HelpAction, argparse._VersionAction)):
                takes_value.update(action.option_strings)
    return takes_value, known


def rejoin_negative_values(argv, takes_value, known) -> list[str]:
    """``--flag -value`` → ``--flag=-value`` for an option that takes one value.

    argparse reads a token that starts with ``-`` as an option unless it looks
    like a negative number, so ``--utc-offset -07:00`` and ``--location
    -33.87,151.21`` failed with "expected one argument".  The next token is
    taken as the value when it is not itself an option (nor a known short
    option with its value attached, ``-j2``); after ``--`` nothing changes.

    Parameters
    ----------
    argv
        The command line's words [text].
    takes_value, known
        Option strings that take one value, and every option string.

    Examples
    --------
    >>> rejoin_negative_values(["--utc-offset", "-07:00", "-q"], {"--utc-offset"}, {"--utc-offset", "-q"})
    ['--utc-offset=-07:00', '-q']
    """
    out, i = [], 0
    argv = list(argv)
    while i < len(argv):
        word = argv[i]
        if word == "--":
            return out + argv[i:]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if word in takes_value and nxt is not None and nxt.startswith("-") and len(nxt) > 1 \
                and not nxt.startswith("--") and nxt not in known and nxt[:2] not in known:
            out.append(f"{word}={nxt}")
            i += 2
            continue
        out.append(word)
        i += 1
    return out


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Python warnings as one line each, like the errors (the file and line are for --debug)."""
    print(f"sunshade: warning: {one_line(message)}", file=sys.stderr if file is None else file)


class _GuardedStream:
    """stdout or stderr that stops printing, never the command, when writing fails.

    A closed pipe (``sunshade batch ... 2>&1 | head -1``) or a full device
    (``> /dev/full``) must not stop a batch half-way, nor turn a finished
    solve into an internal error: the first failed write is remembered, the
    rest of the output is dropped, and :func:`run` decides the exit status.
    """

    def __init__(self, stream):
        self._stream = stream
        self.error: OSError | None = None

    def _failed(self, exc: OSError) -> None:
        self.error = self.error or exc
        # The stream's buffer still holds what failed; point the descriptor at
        # /dev/null so that the interpreter's own flush at exit does not fail again.
        with contextlib.suppress(AttributeError, OSError, ValueError):
            fd = self._stream.fileno()
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, fd)
            os.close(null)

    def write(self, text):
        if self._stream is None:  # started with the descriptor closed (``>&-``): Python gives None
            self.error = self.error or OSError(errno.EBADF, "it is closed")
        elif self.error is None:
            try:
                # A file name's undecodable bytes print as \xNN, as in the error lines.
                self._stream.write(printable(text, keep_lines=True))
            except OSError as exc:
                self._failed(exc)
        return len(text)

    def flush(self):
        if self.error is None and self._stream is not None:
            try:
                self._stream.flush()
            except OSError as exc:
                self._failed(exc)

    def isatty(self) -> bool:
        try:
            return self._stream is not None and self._stream.isatty()
        except (OSError, ValueError):
            return False

    def __getattr__(self, name):
        if self._stream is None:
            raise AttributeError(name)
        return getattr(self._stream, name)


def run(argv=None) -> int:
    """Run the command line; returns the exit code (never raises for user errors)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _GuardedStream(out), _GuardedStream(err)
    try:
        with warnings.catch_warnings():
            if not debug:
                warnings.showwarning = _one_line_warning
            code = _run(argv, debug)
        sys.stdout.flush()
        sys.stderr.flush()
        return _output_status(code, sys.stdout.error)
    finally:
        sys.stdout, sys.stderr = out, err


def _output_status(code: int, error: OSError | None) -> int:
    """The exit code once the result could not be written to stdout.

    A reader that closed the pipe (``| head``) chose to stop reading: the
    command's own status stands.  Any other failure (a full disk, an I/O
    error) lost the result: one line on stderr, and exit 2 unless the command
    had already failed with its own code.
    """
    if error is None or error.errno == errno.EPIPE:
        return code
    print(f"sunshade: error: cannot write to standard output ({error.strerror or error}); "
          "the result is lost: check where the output is redirected", file=sys.stderr)
    return EXIT_USAGE if code == EXIT_OK else code


def _run(argv, debug) -> int:
    try:
        # The first positional word is the command (the global options take no value).
        command = next((a for a in argv if not a.startswith("-")), None)
        parser = build_parser(command if command in COMMANDS else None)
        argv = rejoin_negative_values(argv, *_value_options(parser, command))
        try:
            args = parser.parse_args(argv)
        except _ArgparseError as exc:
            print(f"sunshade: error: {one_line(exc)}", file=sys.stderr)
            return EXIT_USAGE
        except SystemExit as exc:  # --help / --version
            return int(exc.code or 0)
        if not getattr(args, "command", None):
            parser.print_help()
            return EXIT_USAGE
        return int(args.func(args) or 0)
    except SunshadeError as exc:
        if debug:
            raise
        print(f"sunshade: error: {one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("sunshade: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # an internal bug: one line, with a pointer to --debug
        if debug:
            raise
        print(f"sunshade: internal error: {one_line(f'{type(exc).__name__}: {exc}')} "
              "(rerun with --debug for a traceback and please report it)", file=sys.stderr)
        return EXIT_INTERNAL


def main() -> int:
    """The ``sunshade`` console script: :func:`run` in a process of its own."""
    # BLAS's pool on top of sunshade's own threads spins on the tiny products of colour
    # conversion. At one thread, side by side (6 rounds, loaded 2-core machine): a 24 MP
    # automatic solve 1.21 vs 1.38 s of CPU, a pair 0.58 vs 0.65 s, a panorama 0.62 vs 0.77 s,
    # a 5-frame bracket 2.81 vs 2.86 s, none slower in wall. Only here: run() called from
    # Python leaves the caller's pools alone.
    one_library_thread()
    # The command's modules (numpy and the pipeline: ~180 of them) are imported with the cyclic
    # garbage collector paused: imports leave no cyclic garbage, yet it passed over the new
    # objects ~50 times in a ROI solve's start-up (~5-10 ms of CPU). Only here, where the
    # process is the command's own: run() called from Python leaves the collector alone.
    command = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
    if command in COMMANDS and gc.isenabled():
        gc.disable()
        try:
            importlib.import_module(COMMANDS[command].module)
        except KeyboardInterrupt:  # Ctrl-C while ~180 modules load: the same line as in run()
            print("sunshade: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        except Exception:  # run() imports it again and reports the error its own way
            pass
        finally:
            gc.enable()
    return run()
