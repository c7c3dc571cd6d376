"""The ``sunshade`` command line: a thin layer over the library.

``run(argv) -> int`` builds the parser, dispatches to the command module's
``run(args)``, and maps :class:`sunshade.errors.SunshadeError` subclasses to
their exit codes with a one-line message on stderr.  Command modules are
imported only to build their sub-parser and must keep heavy imports (rawpy,
OpenImageIO, colour-science, scikit-image, matplotlib) inside functions, so
``sunshade --help`` and ``sunshade lab`` start fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from sunshade._version import __version__
from sunshade.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_USAGE, SunshadeError

__all__ = [
    "COMMAND_MODULES",
    "build_parser",
    "run",
    "main",
]


#: Sub-command name -> module providing ``add_parser(subparsers, parents)`` and ``run(args)``.
COMMAND_MODULES = {
    "solve": "sunshade.cli.solve",
    "synth": "sunshade.cli.synth",
    "lab": "sunshade.cli.lab",
    "sky": "sunshade.cli.sky",
    "batch": "sunshade.cli.batch",
    "summarize": "sunshade.cli.batch",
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


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full parser, or (``only``) the parser of one sub-command.

    Building every sub-parser imports every command module; a run of one
    command needs only its own, which keeps ``sunshade solve`` start-up to
    the modules it uses.
    """
    parser = _Parser(
        prog="sunshade",
        description="Sun and sky radiometry from photographs: the sun's solid angle "
                    "from how dark a shadow is, and the radiometry lab it comes from.",
        parents=[_common()],
    )
    parser.add_argument("--version", action="version", version=f"sunshade {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    loaded = {}
    for name, modname in COMMAND_MODULES.items():
        if only is not None and name != only:
            continue
        module = loaded.get(modname)
        if module is None:
            try:
                module = importlib.import_module(modname)
            except ModuleNotFoundError as exc:  # a command still being written
                if exc.name == modname:
                    continue
                raise
            loaded[modname] = module
        module.add_parser(sub, name=name, parents=[_common()])
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Python warnings as one line each, like the errors (the file and line are for --debug)."""
    text = " ".join(str(message).split())
    print(f"sunshade: warning: {text}", file=sys.stderr if file is None else file)


def run(argv=None) -> int:
    """Run the command line; returns the exit code (never raises for user errors)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    with warnings.catch_warnings():
        if not debug:
            warnings.showwarning = _one_line_warning
        return _run(argv, debug)


def _run(argv, debug) -> int:
    try:
        # The first positional word is the command (the global options take no value).
        command = next((a for a in argv if not a.startswith("-")), None)
        parser = build_parser(command if command in COMMAND_MODULES else None)
        try:
            args = parser.parse_args(argv)
        except _ArgparseError as exc:
            print(f"sunshade: error: {exc}", file=sys.stderr)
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
        print(f"sunshade: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("sunshade: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return 0
    except Exception as exc:  # an internal bug: one line, with a pointer to --debug
        if debug:
            raise
        print(f"sunshade: internal error: {type(exc).__name__}: {exc} "
              "(rerun with --debug for a traceback and please report it)", file=sys.stderr)
        return EXIT_INTERNAL


def main() -> int:
    return run()
