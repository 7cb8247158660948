"""The one writer of output files: ``atomic_write``.

Maps, path JSON, replay pages and cache entries are all written through it, so a reader
never sees half a file and a failed write leaves the old file as it was.
"""

from __future__ import annotations

import errno
import os
import secrets
import stat

TEMP_SUFFIX = ".tmp"  # atomic_write's temporaries: ".<name>.<random>.tmp" beside the target


def atomic_write(path, data: bytes) -> None:
    """Write ``data`` to ``path`` as Unix tools do; the one writer of every output file.

    - A regular file (new or existing) is written to a temporary file in its folder and
      renamed over it: the file is either the old one or the complete new one, never
      half-written. A new file gets mode ``0o666`` less the umask; a replaced one keeps its
      mode; a file without write permission is refused (PermissionError), as a shell
      redirection refuses it.
    - A symlink is written through: its target is replaced (or created), the link stays.
    - A target that exists and is not a regular file (a FIFO, a terminal, a device) and a
      path through ``/proc`` or ``/dev/fd`` (``/dev/stdout``, ``/proc/self/fd/1``: an open
      file, not a place in a folder) are opened and written directly.

    On any failure (OSError such as ENOSPC, or an interrupt) the error propagates; a
    renamed-over target is left as it was and the temporary file is removed.
    """
    path = os.fspath(path)
    try:
        st = os.stat(path)  # follows symlinks
    except FileNotFoundError:
        st = None  # a new file (perhaps at the end of a dangling link)
    if (st is not None and not stat.S_ISREG(st.st_mode)) or names_an_open_file(path):
        with open(path, "wb") as fh:
            fh.write(data)
        return
    if st is not None and not os.access(path, os.W_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), path)  # a read-only file stays so
    target = os.path.realpath(path)  # a symlink's target is replaced, the link stays
    folder, name = os.path.split(target)
    while True:
        tmp = os.path.join(folder, ".%s.%s%s" % (name, secrets.token_hex(4), TEMP_SUFFIX))
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
            break
        except FileExistsError:
            continue
    try:
        try:
            if st is not None:
                os.fchmod(fd, stat.S_IMODE(st.st_mode))
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def names_an_open_file(path: str) -> bool:
    """True when ``path``, or a symlink it leads through, lies under /proc or /dev/fd."""
    p = os.path.abspath(path)
    for _ in range(40):  # the kernel's own limit on symlink hops
        if p.startswith(("/proc/", "/dev/fd/")):
            return True
        if not os.path.islink(p):
            return False
        p = os.path.abspath(os.path.join(os.path.dirname(p), os.readlink(p)))
    return False
