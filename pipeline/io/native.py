"""The C decoders' side of a read: a file name they can open, and what they print.

Two things LibRaw and OpenImageIO do not handle the way a one-line error needs:

* **File names that are not UTF-8.**  On POSIX a name is bytes; Python carries
  the bytes that do not decode as lone surrogates (``surrogateescape``), and
  both libraries' bindings encode a ``str`` path as strict UTF-8, which fails
  on them (an internal error, exit 70, before this module).
  :func:`openable_path` gives such a file an ASCII name the libraries can
  open: a symbolic link in a private temporary folder, keeping the extension
  that OpenImageIO picks its reader by (``/proc/self/fd/N`` where no link can
  be made).
* **LibRaw's own messages.**  Its default data-error callback prints
  ``<name>: Unexpected end of file`` (or ``data corrupted at N``) on file
  descriptor 2, a second line beside sunshade's one-line error.
  :func:`native_stderr` points descriptor 2 at a temporary file while the
  call runs and hands the caller the lines that name its file, for its own
  message (an error) or warning (a file that decoded anyway).  Decodes on two
  threads at once (a pair's shadow image decodes while the lit one is read)
  share one redirection; a line that names none of the files being decoded
  is written to the real stderr when the last one ends, so nothing else is lost.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
import threading
from pathlib import Path
from typing import Iterator

__all__ = [
    "openable_path",
    "native_stderr",
]


def _utf8(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _plain(text: str) -> bool:
    """Valid UTF-8 without control characters: a name a C library can open and quote on one line."""
    return _utf8(text) and text.isprintable()


@contextlib.contextmanager
def openable_path(path) -> Iterator[str]:
    """A name for ``path`` that C libraries taking a UTF-8 ``str`` can open.

    Parameters
    ----------
    path
        An existing file [file path]; a name with undecodable bytes (lone
        surrogates) is fine.

    Yields
    ------
    str
        ``str(path)`` itself when it is valid UTF-8 without control characters
        (every ordinary name); otherwise (bytes that are not UTF-8, a newline
        that would split LibRaw's message) a symbolic link to it,
        ``<tmp>/image<ext>``, removed when the block ends, or
        ``/proc/self/fd/N`` where no link can be made.
    """
    name = str(path)
    if _plain(name):
        yield name
        return
    suffix = Path(name).suffix
    suffix = suffix if _plain(suffix) else ""
    folder = None
    try:
        folder = tempfile.mkdtemp(prefix="sunshade-")
        link = os.path.join(folder, "image" + suffix)
        os.symlink(os.fsencode(os.path.abspath(name)), link)
    except OSError:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
        folder = None
    if folder is not None:
        try:
            yield link
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        return
    fd = os.open(name, os.O_RDONLY)
    try:
        yield f"/proc/self/fd/{fd}"
    finally:
        os.close(fd)


def _read_all(fd: int) -> bytes:
    """Everything in the file behind ``fd``, leaving its offset at the end (where writes go)."""
    end = os.lseek(fd, 0, os.SEEK_END)
    if not end:
        return b""
    if hasattr(os, "pread"):
        return os.pread(fd, end, 0)
    os.lseek(fd, 0, os.SEEK_SET)  # pragma: no cover - no pread (Windows)
    try:
        return os.read(fd, end)
    finally:
        os.lseek(fd, 0, os.SEEK_END)


class _Redirect:
    """Descriptor 2 pointed at one temporary file while any decode runs (shared by threads)."""

    lock = threading.Lock()
    depth = 0
    saved: int | None = None
    file = None
    names: list[str] = []

    @classmethod
    def enter(cls, name: str) -> bool:
        with cls.lock:
            if cls.depth == 0:
                with contextlib.suppress(OSError, ValueError, AttributeError):
                    sys.stderr.flush()  # what Python had buffered goes where it was going
                try:
                    cls.file = tempfile.TemporaryFile()
                    cls.saved = os.dup(2)
                    os.dup2(cls.file.fileno(), 2)
                except OSError:  # no temporary file or no descriptor 2: leave stderr alone
                    if cls.file is not None:
                        cls.file.close()
                    cls.file = None
                    return False
            cls.depth += 1
            cls.names.append(name)
            return True

    @classmethod
    def leave(cls, name: str) -> list[str]:
        with cls.lock:
            text = _read_all(cls.file.fileno()).decode("utf-8", "replace")
            lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
            alone = len(set(cls.names)) == 1
            mine = [ln for ln in lines if alone or name in ln]
            cls.depth -= 1
            if cls.depth == 0:
                os.dup2(cls.saved, 2)
                os.close(cls.saved)
                others = [ln for ln in lines if not alone and not any(n in ln for n in cls.names)]
                cls.file.close()
                cls.file, cls.saved, cls.names = None, None, []
                if others:
                    with contextlib.suppress(OSError):
                        os.write(2, ("\n".join(others) + "\n").encode("utf-8", "replace"))
            return mine


@contextlib.contextmanager
def native_stderr(name: str) -> Iterator[list[str]]:
    """Capture what C code prints on descriptor 2 while the block runs.

    Parameters
    ----------
    name
        The file name the C library was given (LibRaw starts its messages with
        it) [text].

    Yields
    ------
    list of str
        Empty inside the block; when it ends, the captured lines that name
        ``name`` (every captured line when no other file was being decoded
        meanwhile), stripped.
    """
    lines: list[str] = []
    if not _Redirect.enter(name):
        yield lines
        return
    try:
        yield lines
    finally:
        lines.extend(_Redirect.leave(name))
