"""Writing outputs safely: atomically, and never over an input.

Every file the tool writes (reports, masks, plots, batch tables) goes through
these helpers so that

* a reader never sees half a file, and an interrupted or crashed run leaves
  the previous version of an output intact: data go to a temporary file in
  the destination folder, are flushed to disk, and :func:`os.replace` moves
  them over the target (atomic on POSIX and on Windows within one volume);
* an output path that names one of the run's input images is refused before
  anything is written (``--out lit.dng`` must not destroy the photograph).

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with atomic_path(d / "m.png") as tmp:
...     _ = tmp.write_bytes(b"png")
>>> (d / "m.png").read_bytes()
b'png'
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

from sunshade.errors import UsageError

__all__ = [
    "ensure_not_input",
    "atomic_path",
]


def _umask() -> int:
    # mkstemp creates 0600 files; outputs should get the permissions a plain
    # open() would give.  Reading the mask from /proc avoids os.umask's
    # set-and-restore, which races with other threads creating files.
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): compare the names
        return os.path.abspath(a) == os.path.abspath(b)


def ensure_not_input(path, inputs: Iterable = ()) -> Path:
    """Refuse an output path that is (or links to) one of the inputs.

    Parameters
    ----------
    path
        The output file about to be written.
    inputs
        The run's input files.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    UsageError
        If ``path`` is the same file as an input (hard or symbolic link included).
    """
    p = Path(path)
    for inp in inputs:
        if inp is not None and _same_file(p, Path(inp)):
            raise UsageError(f"output {p} is one of the input files; refusing to overwrite it: "
                             "choose another output path or folder")
    return p


@contextlib.contextmanager
def atomic_path(path, *, suffix: str | None = None, inputs: Iterable = (),
                usage_error: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it over ``path``.

    The temporary file is created private (``mkstemp``) in ``path``'s folder,
    so the final :func:`os.replace` never crosses a file system; before the
    move it gets the mode a plain ``open()`` would have given and its data are
    flushed to disk.  On any exception (including KeyboardInterrupt) the
    temporary file is removed and ``path`` is left as it was.

    Parameters
    ----------
    path
        Final destination [file path]; its folder is created if needed.
    suffix
        Suffix of the temporary name [text] (default ``path``'s own), for
        writers that choose the format from the extension.
    inputs
        Input files that must not be overwritten [file paths] (see
        :func:`ensure_not_input`).
    usage_error
        Report a folder that cannot be created or written as a
        :class:`~sunshade.errors.UsageError` with advice (the commands'
        outputs) [bool]; False lets the ``OSError`` through, for library
        writers whose caller words the message (:mod:`sunshade.synthetic`,
        whose ``sunshade synth`` names the OUTDIR).

    Raises
    ------
    UsageError
        ``path`` is an input, or (``usage_error``) its folder cannot be
        created or written.
    OSError
        Without ``usage_error``: the folder cannot be created or written.
    """
    path = ensure_not_input(path, inputs)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix,
                                   dir=path.parent)
    except OSError as exc:
        if not usage_error:
            raise
        raise UsageError(f"cannot write {path} ({exc.strerror or exc}); check the output folder "
                         "exists and is writable") from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        # Flush the data before the rename: after a power cut the name must not
        # point at an empty file.
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
