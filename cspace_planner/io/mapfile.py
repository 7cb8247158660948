"""The map file format (version 2): writing its bytes and reading them back, bounded.

A map file is::

    MAGIC  b"CSPACEMAP\\n"
    uint32 format version, uint64 header length (little-endian)
    header JSON: joint_names, lower, upper, shape, wrap, meta, payload sizes
    the free bits, packed (numpy.packbits, C order)
    the labels (uint8 per cell: the level that found the cell colliding), zlib-compressed
    SHA-256 of everything before it

:class:`cspace_planner.engine.cmap.CSpaceMap` turns the header and payload into a map and
checks their values; this module checks the bytes: the magic, the version, the checksum,
the JSON types, and the sizes, without ever holding more than the file's size in memory.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import stat
import struct
import zlib
from typing import NamedTuple

import numpy as np

from ..errors import MapError

MAGIC = b"CSPACEMAP\n"
FORMAT_VERSION = 2  # a dense map
TREE_FORMAT_VERSION = 4  # a level tree (engine.tree): its dense levels and the rows computed so far
_DIGEST_LEN = 32  # the SHA-256 that ends the file

MAX_HEADER = 64 << 20  # bytes: a map header is a few kB of JSON; a longer one is refused unread
# The label of a cell where the robot's fixed base (body 0) touches an obstacle: every
# configuration collides. The labels of the other colliding cells are the body numbers 1 to n.
BASE_LEVEL = 255


class HeaderGrid(NamedTuple):
    """What :func:`header_grid` returns: the fields of a map header the grid is made from."""

    shape: tuple  # cells per joint (ints)
    sizes: tuple  # (bytes of the packed free bits, bytes of the compressed labels)
    meta: dict  # the build metadata


class MapFileBytes(NamedTuple):
    """What :func:`read_map_file` returns."""

    header: dict  # the JSON header
    grid: HeaderGrid  # its grid fields, type-checked (header_grid)
    body: memoryview  # the file's bytes before the trailing SHA-256 (checked)
    start: int  # the offset of the payload (free bits, then labels) in ``body``


def _label_bound(cells: int) -> int:
    """The most bytes a zlib stream of ``cells`` label bytes can take: zlib's worst case
    (incompressible input, stored blocks) is n + 5 bytes per 16 kB block + 6 bytes; this
    bound, n + n/1000 + 64, lies above it."""
    return cells + cells // 1000 + 64


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "folder"),
        (stat.S_ISFIFO, "pipe (FIFO)"),
        (stat.S_ISCHR, "character device"),
        (stat.S_ISBLK, "block device"),
        (stat.S_ISSOCK, "socket"),
    ):
        if test(mode):
            return kind
    return "special file"


def _read_exact(fh, n: int) -> bytes:
    """Up to ``n`` bytes from ``fh`` (fewer only at the end of the file)."""
    parts, got = [], 0
    while got < n:
        part = fh.read(n - got)
        if not part:
            break
        parts.append(part)
        got += len(part)
    return b"".join(parts)


def map_bytes(header: dict, bits: bytes, labels: bytes) -> bytes:
    """The bytes of a map file: ``header`` (JSON data; its ``payload`` sizes are set here), the
    packed free ``bits`` and the compressed ``labels``, sealed by the SHA-256."""
    header = dict(header, payload={"bits": len(bits), "labels": len(labels)})
    head = json.dumps(header, sort_keys=True, allow_nan=False).encode()
    body = MAGIC + struct.pack("<IQ", FORMAT_VERSION, len(head)) + head + bits + labels
    return body + hashlib.sha256(body).digest()


def _open_regular(path) -> tuple[int, os.stat_result]:
    """``(fd, stat)`` of the map file at ``path``, opened without blocking (a FIFO is refused, not
    waited on); MapError unless it opens and is a regular file (the fd is then closed)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise MapError("%s: cannot read map file: %s" % (path, exc.strerror or exc)) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise MapError(
                "%s: not a regular file (a %s); a map file must be a regular file" % (path, _file_kind(st.st_mode))
            )
    except BaseException:
        os.close(fd)
        raise
    return fd, st


def read_map_file(path, check_shape) -> MapFileBytes:
    """The header, grid, body and payload offset of the map file at ``path``: its JSON header
    (parsed), its grid fields (type-checked, :func:`header_grid`), the file's bytes before the
    trailing SHA-256 (which is checked), and the offset of the payload in them. ``check_shape(shape, where)`` checks the
    header's grid shape and returns it as a tuple of ints.

    Memory stays about the file's size, whatever the file: ``path`` must be a regular file
    (opened without blocking, so a FIFO is refused rather than waited on); the fixed part and
    the header (at most MAX_HEADER bytes) are read first; the file's size (``os.fstat``) must
    not exceed what the header's grid shape allows (header, packed bits, the largest zlib
    stream of the labels, the digest), and only then is the rest read, into one buffer of that
    size. MapError names the file.
    """
    fd, st = _open_regular(path)
    try:
        with open(fd, "rb", buffering=0) as fh:
            size = st.st_size
            head = _read_head(fh, size, path)
            grid = header_grid(head.header, path)
            shape = check_shape(grid.shape, str(path))
            cells = math.prod(shape)
            start = len(head.lead) + len(head.text)
            most = start + (cells + 7) // 8 + _label_bound(cells) + _DIGEST_LEN
            if size > most:
                raise MapError(
                    "%s: corrupted or padded map file (%d bytes; a map of %s cells with this header "
                    "has at most %d)" % (path, size, " x ".join(map(str, shape)), most)
                )
            view = _read_rest(fh, head, size, path)
    except OSError as exc:
        raise MapError("%s: cannot read map file: %s" % (path, exc.strerror or exc)) from None
    body = view[:-_DIGEST_LEN]  # slices of the file's bytes below are views, not copies
    if hashlib.sha256(body).digest() != view[-_DIGEST_LEN:]:
        raise MapError("%s: corrupted, truncated or padded map file (checksum mismatch)" % path)
    return MapFileBytes(head.header, grid, body, start)


_KIND = {FORMAT_VERSION: "dense", TREE_FORMAT_VERSION: "level-tree"}


class _Head(NamedTuple):
    """The first part of a map file: what :func:`_read_head` read."""

    lead: bytes  # the magic, the format version and the header length
    text: bytes  # the header's JSON text
    header: dict  # the header, parsed


def file_version(path) -> int:
    """The format version of the map file at ``path`` (FORMAT_VERSION: a dense map,
    TREE_FORMAT_VERSION: a level tree); MapError when it cannot be read or is not a map file."""
    try:
        with open(path, "rb") as fh:
            lead = fh.read(len(MAGIC) + 4)
    except OSError as exc:
        raise MapError("%s: cannot read map file: %s" % (path, exc.strerror or exc)) from None
    if not lead.startswith(MAGIC):
        raise MapError("%s: not a cspace-planner map file" % path)
    if len(lead) < len(MAGIC) + 4:
        raise MapError("%s: truncated map file" % path)
    return struct.unpack("<I", lead[len(MAGIC) :])[0]


def _read_head(fh, size: int, path, version_wanted: int = FORMAT_VERSION) -> _Head:
    """The fixed part and the header of the map file ``fh`` of ``size`` bytes; MapError for
    another file, another format version, or a header that is too long, truncated or not JSON."""
    fixed = len(MAGIC) + 12
    lead = _read_exact(fh, fixed)
    if not lead.startswith(MAGIC):
        raise MapError("%s: not a cspace-planner map file" % path)
    if len(lead) < fixed:
        raise MapError("%s: truncated map file" % path)
    version, head_len = struct.unpack("<IQ", lead[len(MAGIC) :])
    if version == 1:
        raise MapError(
            "%s: map format version 1, written by an older cspace-planner without header "
            "protection; rebuild the map" % path
        )
    if version != version_wanted:
        if {version, version_wanted} == {FORMAT_VERSION, TREE_FORMAT_VERSION}:
            raise MapError(
                "%s: a %s map file (format version %d), not a %s one; load it with cspace_planner.load_map"
                % (path, _KIND[version], version, _KIND[version_wanted])
            )
        raise MapError(
            "%s: map format version %d, this cspace-planner reads versions %d and %d; rebuild the map"
            % (path, version, FORMAT_VERSION, TREE_FORMAT_VERSION)
        )
    if head_len > MAX_HEADER:
        raise MapError(
            "%s: corrupted map file (a header of %d bytes; a map header has at most %d)" % (path, head_len, MAX_HEADER)
        )
    if size < fixed + head_len + _DIGEST_LEN:
        raise MapError("%s: truncated map file (header)" % path)
    text = _read_exact(fh, head_len)
    if len(text) < head_len:
        raise MapError("%s: truncated map file (header)" % path)
    try:
        header = json.loads(text.decode())
    except (ValueError, UnicodeDecodeError, RecursionError):
        raise MapError("%s: corrupted map header (not JSON)" % path) from None
    return _Head(lead, text, header)


def _read_rest(fh, head: _Head, size: int, path) -> memoryview:
    """The whole file's ``size`` bytes, in one buffer: ``head`` and the rest of ``fh`` read
    after it; MapError when the file shrinks or grows meanwhile."""
    start = len(head.lead) + len(head.text)
    data = bytearray(size)
    data[: len(head.lead)], data[len(head.lead) : start] = head.lead, head.text
    view = memoryview(data)
    got = start
    while got < size:
        n = fh.readinto(view[got:])
        if not n:
            raise MapError("%s: truncated map file (it shrank while being read)" % path)
        got += n
    if fh.read(1):
        raise MapError("%s: padded map file (it grew while being read)" % path)
    return view


def header_grid(header, path) -> HeaderGrid:
    """The shape, payload sizes and meta of a map header, after checking the JSON types of
    every field the grid is made from (values are checked by
    :func:`cspace_planner.engine.cmap.check_grid`)."""

    def bad(field, value):
        return MapError("%s: corrupted map header: %s = %.80r" % (path, field, value))

    if not isinstance(header, dict):
        raise bad("header", header)
    for key in ("joint_names", "lower", "upper", "shape", "wrap"):
        if not isinstance(header.get(key), list):
            raise bad(key, header.get(key))
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in header["shape"]):
        raise bad("shape", header["shape"])
    for key in ("lower", "upper"):
        if not all(is_real(v) for v in header[key]):
            raise bad(key, header[key])
    if not all(isinstance(v, bool) for v in header["wrap"]):
        raise bad("wrap", header["wrap"])
    pay = header.get("payload")
    sizes = (pay.get("bits"), pay.get("labels")) if isinstance(pay, dict) else (None, None)
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in sizes):
        raise bad("payload", pay)
    meta = header.get("meta", {})
    if not isinstance(meta, dict):
        raise bad("meta", meta)
    return HeaderGrid(tuple(header["shape"]), sizes, meta)


def inflate(blob, cells: int, path) -> bytes:
    """The ``cells`` label bytes zlib-compressed in ``blob``. The input is fed in small pieces
    and never inflated more than one byte past ``cells``, so a small file whose labels would
    inflate to gigabytes fails fast, in memory bounded by the grid."""
    dec = zlib.decompressobj()
    raw = bytearray()
    piece = 1 << 16
    end = 0
    try:
        for end in range(piece, len(blob) + piece, piece):
            raw += dec.decompress(blob[end - piece : end], cells + 1 - len(raw))
            if len(raw) > cells or dec.unconsumed_tail:
                raise MapError(
                    "%s: corrupted map file (the labels inflate beyond the %d cells of the grid)" % (path, cells)
                )
            if dec.eof:
                break
    except zlib.error:
        raise MapError("%s: corrupted map file (labels)" % path) from None
    if not dec.eof or dec.unused_data or end < len(blob) or len(raw) != cells:
        raise MapError("%s: corrupted map file (%d labels for %d cells)" % (path, len(raw), cells))
    return bytes(raw)


def is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


META_DEPTH = 32  # nesting levels of meta: build_cspace writes 4; a dict that contains itself is refused
_INT_BOUND = 1 << 63  # |int| in meta: larger ones would not read back (Python's int-string limit)


def jsonable(obj, where, field="meta", depth=0):
    """``obj`` (a map's meta or a value in it) as plain JSON data: dicts with string keys,
    lists (from lists, tuples and numeric or bool numpy arrays), str, int (within +-2^63),
    finite float, bool and None (numpy scalars become their Python values). Anything else, a
    non-finite number, or nesting deeper than META_DEPTH (a dict or list that contains
    itself) is a MapError naming ``where`` and the field."""
    if depth > META_DEPTH:
        raise MapError(
            "%s: meta field %s nests more than %d levels deep (does it contain itself?)" % (where, field, META_DEPTH)
        )
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            if not isinstance(key, str):
                raise MapError("%s: meta field %s has a key %.80r that is not a string" % (where, field, key))
            out[key] = jsonable(value, where, key if depth == 0 else "%s.%s" % (field, key), depth + 1)
        return out
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, where, "%s[%d]" % (field, k), depth + 1) for k, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf" or obj.ndim > META_DEPTH - depth:
            raise MapError("%s: meta field %s is an array of %s, not JSON data" % (where, field, obj.dtype))
        return jsonable(obj.tolist(), where, field, depth)
    if isinstance(obj, np.generic) and obj.dtype.kind in "biuf":
        obj = obj.item()
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, int):
        if abs(obj) >= _INT_BOUND:
            raise MapError("%s: meta field %s: an integer of %d bits, beyond +-2^63" % (where, field, obj.bit_length()))
        return obj
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise MapError("%s: meta field %s = %r must be a finite number" % (where, field, obj))
        return obj
    raise MapError(
        "%s: meta field %s holds a %s, not JSON data (dict, list, str, int, float, bool or None)"
        % (where, field, type(obj).__name__)
    )


def tree_bytes(header: dict, dense_bits: bytes, levels: list) -> bytes:
    """The bytes of a level-tree map file (format TREE_FORMAT_VERSION)::

        MAGIC, uint32 version, uint64 header length, header JSON
        the dense levels' free bits, packed (C order)
        per deeper level, in order: its row keys (int32 little-endian, rows x (k - 1): the
        prefix cells), then its rows' bits (each row's N_k bits packed on their own)
        SHA-256 of everything before it

    ``levels``: per deeper level, ``(k, keys bytes, bits bytes, row count)``; the header's
    ``payload`` (sizes) is set here."""
    header = dict(
        header,
        payload={
            "dense_bits": len(dense_bits),
            "levels": [{"level": k, "rows": m, "keys": len(kb), "bits": len(bb)} for k, kb, bb, m in levels],
        },
    )
    head = json.dumps(header, sort_keys=True, allow_nan=False).encode()
    parts = [MAGIC, struct.pack("<IQ", TREE_FORMAT_VERSION, len(head)), head, dense_bits]
    for _, kb, bb, _ in levels:
        parts += [kb, bb]
    body = b"".join(parts)
    return body + hashlib.sha256(body).digest()


class TreeFileBytes(NamedTuple):
    """What :func:`read_tree_file` returns."""

    header: dict  # the JSON header (types of the grid fields checked)
    body: memoryview  # the file's bytes before the trailing SHA-256 (checked)
    start: int  # the offset of the payload in ``body``


def read_tree_file(path, max_bytes: int) -> TreeFileBytes:
    """The header, body and payload offset of the level-tree file at ``path``: a regular file
    of at most ``max_bytes`` bytes (checked before the rest is read), the magic, the version,
    the header's JSON and grid field types, and the checksum. MapError names the file."""
    fd, st = _open_regular(path)
    try:
        with open(fd, "rb", buffering=0) as fh:
            size = st.st_size
            if size > max_bytes:
                raise MapError("%s: a level-tree file of %d bytes, more than the %d allowed" % (path, size, max_bytes))
            head = _read_head(fh, size, path, TREE_FORMAT_VERSION)
            header_grid(dict(head.header, payload={"bits": 0, "labels": 0}), path)
            view = _read_rest(fh, head, size, path)
    except OSError as exc:
        raise MapError("%s: cannot read map file: %s" % (path, exc.strerror or exc)) from None
    body = view[:-_DIGEST_LEN]
    if hashlib.sha256(body).digest() != view[-_DIGEST_LEN:]:
        raise MapError("%s: corrupted, truncated or padded map file (checksum mismatch)" % path)
    return TreeFileBytes(head.header, body, len(head.lead) + len(head.text))
