"""The command line's output files: written to temporaries beside their targets and
moved into place only when the whole command succeeds, and only over regular
files or new paths (docs/scenarios.md, "Outputs"). A FIFO, a device, a directory,
a symbolic link (not followed) or a file the command reads is refused before any
work, with a ``ValueError`` naming the option and the path.
"""

from __future__ import annotations

import contextvars
import os
import stat
import tempfile
from pathlib import Path


#: The input files of the running command (``main`` sets them from SCENARIO): no
#: output may name one.
INPUT_FILES: contextvars.ContextVar[tuple] = contextvars.ContextVar("inputs", default=())


_KINDS = ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _not_regular(path: Path) -> str | None:
    """What ``path`` is when it exists and is not a regular file (its last
    component not followed), else None."""
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None     # a new path (its directory is checked on its own)
    if stat.S_ISREG(mode):
        return None
    return next((kind for test, kind in _KINDS if test(mode)), "not a regular file")


def refuse_special(option: str, path: Path):
    """Outputs are new files moved into place (``os.replace``), which would put a
    regular file where a FIFO, a device or a directory was, or replace a symbolic
    link itself: refused. A link is not followed either (docs/scenarios.md)."""
    kind = _not_regular(path)
    if kind is None:
        return
    if kind == "a symbolic link":
        raise ValueError(f"{option} {str(path)!r} is a symbolic link (to {os.readlink(path)!r}): "
                         "outputs replace regular files only; name the target itself")
    raise ValueError(f"{option} {str(path)!r} is {kind}, not a regular file: outputs are "
                     "written to a new file and moved into place, which would replace it")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def check_output(option: str, path: Path, suffixes=None):
    """Fails before any work if ``path`` cannot be written, so a long simulation
    does not end in an error, or if writing it would replace something other than
    a regular file, or an input of the command."""
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ValueError(f"{option} must end in {', '.join(suffixes)}, got {str(path)!r}")
    refuse_special(option, path)
    directory = path.parent
    if not directory.is_dir():
        raise ValueError(f"{option}: directory {str(directory)!r} does not exist")
    if not os.access(directory, os.W_OK):
        raise ValueError(f"{option}: directory {str(directory)!r} is not writable")
    for source in INPUT_FILES.get():
        if _same_file(path, source):
            raise ValueError(f"{option} {str(path)!r} is the scenario file the command reads")


class StagedOutputs:
    """Output files written to temporaries beside their targets (same suffix, so
    writers that go by extension still work) and moved into place with
    ``os.replace`` only if the whole command succeeds, and only over regular
    files or new paths (checked again just before, for every target, so that
    nothing is replaced if one has become a FIFO or a link meanwhile)."""

    def __init__(self):
        self._pending: list[tuple[Path, Path]] = []

    def path_for(self, target: Path) -> Path:
        descriptor, temporary = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}.", suffix=target.suffix)
        # mkstemp creates 0600 whatever the umask; the target should get what
        # open() would give it (0644 under the usual umask 022).
        os.fchmod(descriptor, 0o666 & ~_umask())
        os.close(descriptor)
        self._pending.append((Path(temporary), target))
        return Path(temporary)

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        try:
            if kind is None:
                for _, target in self._pending:
                    refuse_special("output", target)
                for temporary, target in self._pending:
                    os.replace(temporary, target)
        finally:
            for temporary, _ in self._pending:
                temporary.unlink(missing_ok=True)
        return False


def _umask() -> int:
    # The only portable way to read the umask is to set it.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
