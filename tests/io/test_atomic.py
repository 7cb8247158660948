"""io.atomic.atomic_write, the one writer of every output file: Unix conventions (umask, modes,
symlinks written through, FIFOs and devices written directly, nothing half-written on a full disk)."""

from __future__ import annotations

import errno
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

import cspace_planner.io.mapfile as mapfile_mod
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.io.atomic import atomic_write


def only(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture
def renames_stay_in(tmp_path, monkeypatch):
    """os.replace / os.rename refuse any destination outside tmp_path: a writer that wrongly
    renamed over a device or /dev/stdout (these tests may run as root) fails instead."""

    def guarded(real):
        def rename(src, dst, *a, **k):
            if not os.path.realpath(os.path.dirname(os.path.abspath(dst))).startswith(str(tmp_path)):
                raise PermissionError(errno.EPERM, "test guard: rename onto %s" % dst)
            return real(src, dst, *a, **k)

        return rename

    monkeypatch.setattr(os, "replace", guarded(os.replace))
    monkeypatch.setattr(os, "rename", guarded(os.rename))


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield lambda m: os.umask(m)
    os.umask(old)


def test_a_new_file_follows_the_umask(tmp_path, umask):
    for mask in (0o022, 0o077, 0o002):
        umask(mask)
        path = tmp_path / ("new%o" % mask)
        atomic_write(path, b"x")
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert only(tmp_path) == ["new2", "new22", "new77"]


def test_a_replaced_file_keeps_its_mode_and_content_is_replaced(tmp_path, umask):
    umask(0o077)
    path = tmp_path / "out.json"
    path.write_bytes(b"old content, longer than the new")
    path.chmod(0o640)
    atomic_write(path, b"new")
    assert path.read_bytes() == b"new" and stat.S_IMODE(path.stat().st_mode) == 0o640
    assert only(tmp_path) == ["out.json"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write any file")
def test_a_read_only_file_is_refused_and_kept(tmp_path):
    path = tmp_path / "ro.json"
    path.write_bytes(b"keep")
    path.chmod(0o444)
    with pytest.raises(PermissionError):
        atomic_write(path, b"new")
    assert path.read_bytes() == b"keep" and only(tmp_path) == ["ro.json"]


def test_a_symlink_is_written_through(tmp_path, umask):
    target_dir = tmp_path / "real"
    target_dir.mkdir()
    target = target_dir / "map.cspace"
    target.write_bytes(b"old")
    target.chmod(0o600)
    link = tmp_path / "link.cspace"
    link.symlink_to(target)
    atomic_write(link, b"new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes() == b"new" and stat.S_IMODE(target.stat().st_mode) == 0o600
    assert only(tmp_path) == ["link.cspace", "real"] and only(target_dir) == ["map.cspace"]
    # a chain of links, relative ones included, and a dangling link: the final target is created
    (tmp_path / "link2").symlink_to("link.cspace")
    atomic_write(tmp_path / "link2", b"newer")
    assert target.read_bytes() == b"newer" and (tmp_path / "link2").is_symlink()
    dangling = tmp_path / "dangling"
    dangling.symlink_to(target_dir / "created.json")
    umask(0o027)
    atomic_write(dangling, b"made")
    assert dangling.is_symlink() and (target_dir / "created.json").read_bytes() == b"made"
    assert stat.S_IMODE((target_dir / "created.json").stat().st_mode) == 0o640
    # a map saved through a link: the link stays, the map loads
    m = CSpaceMap(np.ones((3, 3), bool), ["a", "b"], [0, 0], [1, 1])
    m.save(link)
    assert link.is_symlink() and CSpaceMap.load(link).shape == (3, 3)


def test_a_fifo_is_written_directly(tmp_path, renames_stay_in):
    import threading

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    link = tmp_path / "to_pipe"
    link.symlink_to(fifo)
    got = []
    for where in (fifo, link):
        reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
        reader.start()
        atomic_write(where, b"through the fifo" * 1000)
        reader.join(10)
        assert got.pop() == b"through the fifo" * 1000
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and link.is_symlink()
    assert only(tmp_path) == ["pipe", "to_pipe"]


def test_proc_fd_paths_and_a_terminal_are_written_directly(tmp_path, renames_stay_in):
    r, w = os.pipe()
    try:
        link = tmp_path / "fd_link"
        link.symlink_to("/proc/self/fd/%d" % w)
        atomic_write("/proc/self/fd/%d" % w, b"one ")
        atomic_write(link, b"two")
        assert os.read(r, 100) == b"one two"
        assert link.is_symlink() and only(tmp_path) == ["fd_link"]
    finally:
        os.close(r)
        os.close(w)
    master, slave = os.openpty()
    try:
        atomic_write(os.ttyname(slave), b"tty")
        assert os.read(master, 100).endswith(b"tty")
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("name", ["/dev/stdout", "/proc/self/fd/1", "link"])
def test_dev_stdout_reaches_the_pipe(tmp_path, name):
    link = tmp_path / "link"
    link.symlink_to("/dev/stdout")
    where = str(link) if name == "link" else name
    # renames are refused in the child: a writer that wrongly renamed over /dev/stdout fails
    code = (
        "import os\n"
        "def refuse(*a, **k): raise PermissionError('test guard: rename %%r' %% (a,))\n"
        "os.replace = os.rename = refuse\n"
        "from cspace_planner.io.atomic import atomic_write\n"
        "atomic_write(%r, b'to stdout')\n" % where
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert run.returncode == 0 and run.stdout == b"to stdout", run.stderr
    assert link.is_symlink() and only(tmp_path) == ["link"]


def test_a_full_disk_leaves_nothing_half_written(tmp_path, monkeypatch, renames_stay_in):
    # through a link to /dev/full: ENOSPC, the link stays
    link = tmp_path / "full"
    link.symlink_to("/dev/full")
    with pytest.raises(OSError) as info:
        atomic_write(link, b"x" * 100_000)
    assert info.value.errno == errno.ENOSPC and link.is_symlink() and only(tmp_path) == ["full"]
    # a regular file on a disk that fills up half-way through the write (and at fsync)
    path = tmp_path / "out.json"
    path.write_bytes(b"old")
    real_write = os.write
    calls = []

    def filling(fd, data):
        calls.append(len(data))
        if len(calls) > 1:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, bytes(data[: len(data) // 2]))

    monkeypatch.setattr(mapfile_mod.os, "write", filling)
    with pytest.raises(OSError) as info:
        atomic_write(path, b"y" * 100_000)
    monkeypatch.undo()
    assert info.value.errno == errno.ENOSPC and len(calls) == 2
    assert path.read_bytes() == b"old" and only(tmp_path) == ["full", "out.json"]

    def no_sync(fd):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(mapfile_mod.os, "fsync", no_sync)
    with pytest.raises(OSError):
        CSpaceMap(np.ones((3, 3), bool), ["a", "b"], [0, 0], [1, 1]).save(tmp_path / "new.cspace")
    assert only(tmp_path) == ["full", "out.json"]


def test_a_folder_or_a_missing_folder_is_an_os_error(tmp_path):
    with pytest.raises(IsADirectoryError):
        atomic_write(tmp_path, b"x")
    with pytest.raises(FileNotFoundError):
        atomic_write(tmp_path / "no" / "such.json", b"x")
    assert only(tmp_path) == []
