"""The failure taxonomy: every error a user can cause maps to one exit code.

The library raises these; only :mod:`sunshade.cli` turns them into messages
and exit codes, so library callers get exceptions, never ``sys.exit``.

Who raises what
---------------
* The **pure layers** (:mod:`sunshade.physics`, :mod:`sunshade.image`:
  computation over numbers and arrays) never name a command-line flag and
  import only :class:`RegionError` and :class:`PhysicsError` from here.

  - A *data-dependent refusal* — a region with no usable samples, no shadow
    found, a clipped region, the sun below the horizon, tristimulus values
    without a positive luminance — raises one of those two, with a message
    naming parameters and quantities (and the image's ``path``, which is
    data).  Both are also :class:`ValueError`, so a library caller may catch
    that.
  - A *parameter error* (an out-of-range argument, an unknown projection or
    colourspace name, a segment scale the frame cannot hold) raises plain
    :class:`ValueError` or :class:`TypeError`, naming the parameter.  A
    missing optional dependency (pvlib) is an :class:`ImportError`.

* The **app layer** (:mod:`sunshade.app`, and :mod:`sunshade.io` for what it
  reads) knows the flags.  It validates a user-controlled value before
  handing it down, or converts the pure layer's exception *at that one call
  site* — never around a broad block, so a ``ValueError`` from a bug still
  surfaces as an internal error (exit 70).  Where a refusal needs the user's
  next step it adds the flag hint (:meth:`SunshadeError.with_hint`; e.g. "give
  --lit-roi X,Y,W,H and --shadow-roi X,Y,W,H" in :mod:`sunshade.app.auto`),
  and a pure layer's parameter error becomes a :class:`UsageError` naming the
  flag (:func:`usage_error`), an ImportError a :class:`MetadataError`.

* The **CLI** (:mod:`sunshade.cli`) maps every :class:`SunshadeError` to its
  exit code with one line on stderr.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

__all__ = [
    "EXIT_OK",
    "EXIT_ROWS_FAILED",
    "EXIT_USAGE",
    "EXIT_UNREADABLE",
    "EXIT_METADATA",
    "EXIT_REGION",
    "EXIT_PHYSICS",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "SunshadeError",
    "UsageError",
    "ConfigError",
    "UnreadableFileError",
    "MetadataError",
    "RegionError",
    "PhysicsError",
    "usage_error",
    "quote",
    "printable",
    "one_line",
    "MAX_QUOTE_CHARS",
    "MAX_MESSAGE_CHARS",
]


EXIT_OK = 0


EXIT_ROWS_FAILED = 1


EXIT_USAGE = 2


EXIT_UNREADABLE = 3


EXIT_METADATA = 4


EXIT_REGION = 5


EXIT_PHYSICS = 6


EXIT_INTERNAL = 70


EXIT_INTERRUPTED = 130


class SunshadeError(Exception):
    """Base class: a problem with the user's input, reported in one line.

    Parameters
    ----------
    message
        What is wrong and what to do about it.
    path
        The file the problem is in, if any; it is prefixed to the message.
    """

    exit_code = EXIT_INTERNAL
    kind = "error"

    def __init__(self, message: str, *, path=None):
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message

    def with_hint(self, hint: str) -> SunshadeError:
        """The same error (class and path) with ``hint`` appended to the message.

        Parameters
        ----------
        hint
            What the user can do, as the app words it, e.g. ``"; give
            --lit-roi X,Y,W,H ..."`` [text]; appended as it is.
        """
        return type(self)(f"{self.message}{hint}", path=self.path)


class UsageError(SunshadeError):
    """A flag or argument is missing, malformed or out of range."""

    exit_code = EXIT_USAGE
    kind = "usage"


class ConfigError(UsageError):
    """A TOML configuration file has an unknown key, a wrong type or a bad value."""

    kind = "config"


class UnreadableFileError(SunshadeError):
    """A file is missing, truncated, corrupt or of an unsupported format."""

    exit_code = EXIT_UNREADABLE
    kind = "unreadable"


class MetadataError(SunshadeError):
    """Metadata that the computation needs is missing and no flag supplies it."""

    exit_code = EXIT_METADATA
    kind = "metadata"


class RegionError(SunshadeError, ValueError):
    """A region is empty, outside the frame, clipped, or not found (a ValueError too)."""

    exit_code = EXIT_REGION
    kind = "region"


class PhysicsError(SunshadeError, ValueError):
    """The inputs leave the model's valid range (no direct sun, sun below the horizon ...); a ValueError too."""

    exit_code = EXIT_PHYSICS
    kind = "physics"


def usage_error(exc: Exception, flags: Mapping[str, str]) -> UsageError:
    """A pure layer's parameter error as the :class:`UsageError` the command line reports.

    The pure layers start such a message with the parameter's name
    (``"fov_deg must be in (0, 360) degrees, got 400"``); the app knows which
    flag sets it (``{"fov_deg": "--fov"}``), and the user reads ``"--fov must
    be in (0, 360) degrees, got 400"``.

    Parameters
    ----------
    exc
        The ValueError or TypeError [-].
    flags
        Parameter name → the flag that sets it [text].

    Returns
    -------
    UsageError
        The message with its leading parameter name replaced by the flag, or
        unchanged when it starts with none of them.

    Examples
    --------
    >>> str(usage_error(ValueError("fov_deg must be positive"), {"fov_deg": "--fov"}))
    '--fov must be positive'
    """
    message = str(exc)
    for name, flag in flags.items():
        if message.startswith(name) and not message[len(name):len(name) + 1].isidentifier():
            return UsageError(flag + message[len(name):])
    return UsageError(message)


#: The most characters of a user's value a message quotes (:func:`quote`).
MAX_QUOTE_CHARS = 80


def quote(value, *, limit: int = MAX_QUOTE_CHARS) -> str:
    """``repr(value)`` for a message, cut to about ``limit`` characters.

    Every message that quotes what a user gave (a flag's value, a config
    value, a manifest cell, a file name inside the text) goes through here, so
    a 10 MB config value cannot make a 15 MB "one-line" error, and an integer
    too long for ``repr`` (Python refuses more than 4300 digits) cannot turn
    the error into another one.

    Parameters
    ----------
    value
        Anything [-].
    limit
        Characters of the repr kept [characters].

    Returns
    -------
    str
        The repr, or its start and end around ``…(N characters)…``.

    Examples
    --------
    >>> quote("abc")
    "'abc'"
    >>> quote("x" * 1000, limit=20)
    "'xxxxxxx…(1002 characters)…xxxxxx'"
    """
    try:
        text = repr(value)
    except ValueError:  # an int of more than sys.get_int_max_str_digits() digits
        return f"<an integer of {value.bit_length()} bits>" if isinstance(value, int) else "<value>"
    if len(text) <= limit:
        return text
    head = max(limit // 2 - 2, 1)
    tail = max(limit - head - 5, 1)
    return f"{text[:head]}…({len(text)} characters)…{text[-tail:]}"


# C0 controls, DEL and the C1 controls (a newline in a file name breaks a one-line message),
# and lone surrogates: the bytes of a file name that are not UTF-8 (os.fsdecode's surrogateescape).
_UNPRINTABLE = re.compile("[\x00-\x1f\x7f-\x9f\ud800-\udfff]")
_UNPRINTABLE_KEEPING_LINES = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\ud800-\udfff]")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(match: re.Match) -> str:
    ch = match.group()
    code = ord(ch)
    if ch in _NAMED:
        return _NAMED[ch]
    if 0xDC80 <= code <= 0xDCFF:  # a byte that is not UTF-8, as surrogateescape carries it
        return f"\\x{code - 0xDC00:02x}"
    return f"\\x{code:02x}" if code <= 0xFF else f"\\u{code:04x}"


def printable(text, *, keep_lines: bool = False) -> str:
    """``text`` with control characters and undecodable file-name bytes escaped.

    A file name is bytes on POSIX: Python carries the bytes that are not UTF-8
    as lone surrogates (``surrogateescape``), which no UTF-8 file or terminal
    can hold, and a name may contain a newline.  Both are written the way
    Python's ``backslashreplace`` writes them: a byte 0xFF as ``\\xff``, a
    newline as ``\\n``, a tab as ``\\t``, other controls as ``\\xNN``.  The
    error lines, the batch rows (JSON and CSV alike) and their ``--resume``
    keys use this one escape, so a name reads the same everywhere and a
    resumed run recognises it.

    Parameters
    ----------
    text
        Any text [text]; non-strings are converted with ``str``.
    keep_lines
        Leave newlines, carriage returns and tabs as they are (a table on
        stdout), escaping only the rest [bool].

    Returns
    -------
    str
        Valid UTF-8, on one line unless ``keep_lines`` (unchanged when nothing
        needs escaping).

    Examples
    --------
    >>> printable("bad\\udcffname\\n.dng")
    'bad\\\\xffname\\\\n.dng'
    """
    text = str(text)
    pattern = _UNPRINTABLE_KEEPING_LINES if keep_lines else _UNPRINTABLE
    return pattern.sub(_escape, text) if pattern.search(text) else text


#: An error line longer than this is cut in the middle (its start names the file,
#: its end says what to do); messages quote user values through :func:`quote`, so
#: only a third party's text (a decoder's, argparse's) gets this long.
MAX_MESSAGE_CHARS = 2000


def one_line(text) -> str:
    """A message as the one line ``sunshade`` prints and a batch row's ``error`` holds.

    Parameters
    ----------
    text
        The message [text] (``str`` of an exception).

    Returns
    -------
    str
        :func:`printable` (a newline in a file name becomes ``\\n``), cut in
        the middle to at most about :data:`MAX_MESSAGE_CHARS` characters.

    Examples
    --------
    >>> one_line("a.dng\\nb.dng: file not found")
    'a.dng\\\\nb.dng: file not found'
    """
    text = printable(text)
    if len(text) > MAX_MESSAGE_CHARS:
        keep = MAX_MESSAGE_CHARS // 2
        text = f"{text[:keep]} …({len(text) - 2 * keep} characters cut)… {text[-keep:]}"
    return text
