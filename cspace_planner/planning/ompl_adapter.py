"""The OMPL adapter: serves a ``CSpaceMap`` to OMPL.

This module owns the correspondence between URDF joint values and OMPL states
(``state_space``, ``state_to_q``, ``q_to_state``), the O(1) bitmap
``CSpaceValidityChecker`` (and its plain-function form ``validity_function``), the exact voxel-traversal ``CSpaceMotionValidator``,
and the pure traversal functions they rest on (``cells_on_segment``,
``segment_is_free``). ``plan`` and ``PlanResult`` live in ``planning.py``.
OMPL is imported only in these two modules. Whether the compiled lookup and walk
(``_gridcheck``) or their Python forms are used is chosen by :mod:`cspace_planner.backend`.

Conventions. ``t = (q - lower) * scale`` is a joint value in cell units
(``scale = N / (upper - lower)``); cell ``i`` of an axis is the closed interval
``[i, i + 1]`` in ``t``. On wrapping (continuous) joints ``q`` is first taken
mod 2π into ``[lower, lower + 2π)``, exactly as ``CSpaceMap`` does, and cell
indices are taken mod ``N``. A straight motion is certified when every point of
it lies in at least one free closed cell; the test is exact except where it is
conservative on purpose: a motion through an exact cell edge or corner needs the
cells around that edge or corner too, and a motion lying in a cell face along its
whole length must stay on one side of it (so certified motions only ever pass
between face-adjacent cells, the connectivity ``planning`` uses).

Python subclasses of OMPL classes here hold no ``SpaceInformation`` (a
reference cycle through C++ that the nanobind bindings may report as a leak at
interpreter exit). The compiled per-call functions are stored as instance attributes, which
nanobind's trampoline finds before the class method (measured faster); the
class methods give the same answers and are used if a binding looks the
method up on the type instead.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import math
import struct
import weakref
from itertools import product
from typing import NamedTuple

import numpy as np
from ompl import base as ob

from .. import backend
from ..engine.cmap import CSpaceMap
from ..errors import PlanningError
from ..model.geometry import TWO_PI


log = logging.getLogger(__name__)

_TIE_TOL = 1e-12  # crossings closer than this (in segment parameter) count as simultaneous
_FAST_MAX_CROSSINGS = 2000  # above this many cell crossings the numpy traversal is faster (measured)
_MAX_WALK = 10 ** 7  # cell crossings; longer motions (many turns of a continuous joint) are not certified
_TUPLE_TABLE_MAX = 1 << 15  # cells; larger grids use a bytes table (1 byte per cell: fewer cache misses)


_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def map_cached(cmap, kind: str, build):
    """``build()`` once per map: cached on the map object (weakly) under ``kind``.

    A ``CSpaceMap`` never changes (its free bits are a read-only snapshot), so its entries
    are keyed by the map alone; any other object with a ``free`` array (duck-typed maps)
    is keyed by a digest of its bits, so bits changed in place are recomputed. Used for
    lookup tables and component labels.
    """
    if isinstance(cmap, CSpaceMap):
        key = True
    else:
        free = np.ascontiguousarray(cmap.free, dtype=bool)
        key = (free.shape, hashlib.blake2b(np.packbits(free).tobytes(), digest_size=16).digest())
    try:
        entry = _CACHE.setdefault(cmap, {})
    except TypeError:  # not weak-referenceable: no caching
        return build()
    hit = entry.get(kind)
    if hit is not None and hit[0] == key:
        return hit[1]
    value = build()
    entry[kind] = (key, value)
    return value


# -- joints and state spaces -------------------------------------------------

def joint_info(joints) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """``(names, lower, upper, wrap)`` of a ``Chain`` or ``CSpaceMap`` (duck-typed).

    joints : anything with ``joint_names``, ``lower``, ``upper`` and either ``wrap``
        ((n,) bool) or ``kinds`` (JointKind; CONTINUOUS wraps)
    returns names (n str), lower, upper ((n,) float, rad or m), wrap ((n,) bool)
    """
    names = tuple(joints.joint_names)
    lower = np.asarray(joints.lower, dtype=float).reshape(len(names))
    upper = np.asarray(joints.upper, dtype=float).reshape(len(names))
    wrap = getattr(joints, "wrap", None)
    if wrap is None:
        wrap = [getattr(k, "name", str(k)).upper() == "CONTINUOUS" for k in joints.kinds]
    wrap = np.asarray(wrap, dtype=bool).reshape(len(names))
    for k in np.flatnonzero(wrap):
        if abs(upper[k] - lower[k] - TWO_PI) > 1e-9:
            raise PlanningError("joint %r is continuous but its range [%g, %g] does not span 2 pi; an SO(2) "
                                "axis needs exactly one turn" % (names[k], lower[k], upper[k]))
    return names, lower, upper, wrap


def state_space(joints, *, cover_turns: int | None = None) -> ob.StateSpace:
    """The OMPL state space of a chain or map, one dimension per joint in joint order.

    joints : ``Chain`` or ``CSpaceMap`` (see :func:`joint_info`)
    cover_turns : None, or K >= 0 to unroll every continuous joint into a RealVector
        dimension over ``[lower - 2πK, upper + 2πK]`` (a covering space: straight
        lines there are linear in the joint value, and a validity check takes the value
        mod 2π). Used for planners whose samplers need a RealVector space.

    Without wrapping joints (or with ``cover_turns``) this is a plain
    ``RealVectorStateSpace`` with the joint limits as bounds, dimension k named after
    joint k. Otherwise it is a ``CompoundStateSpace`` whose subspaces, in joint order,
    are one ``RealVectorStateSpace`` per run of consecutive non-wrapping joints and
    one ``SO2StateSpace`` per continuous joint (weights 1; OMPL sums the subspace
    distances). SO2 values lie in [-π, π); use :func:`state_to_q` / :func:`q_to_state`.
    """
    names, lower, upper, wrap = joint_info(joints)
    n = len(names)
    if cover_turns is not None or not wrap.any():
        k_turns = int(cover_turns or 0)
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for k in range(n):
            pad = TWO_PI * k_turns if wrap[k] else 0.0
            bounds.setLow(k, float(lower[k] - pad))
            bounds.setHigh(k, float(upper[k] + pad))
        space.setBounds(bounds)
        for k in range(n):
            space.setDimensionName(k, names[k])
        return space
    space = ob.CompoundStateSpace()
    k = 0
    while k < n:
        if wrap[k]:
            sub = ob.SO2StateSpace()
            sub.setName(names[k])
            k += 1
        else:
            run = [k]
            while run[-1] + 1 < n and not wrap[run[-1] + 1]:
                run.append(run[-1] + 1)
            sub = ob.RealVectorStateSpace(len(run))
            bounds = ob.RealVectorBounds(len(run))
            for i, j in enumerate(run):
                bounds.setLow(i, float(lower[j]))
                bounds.setHigh(i, float(upper[j]))
                sub.setDimensionName(i, names[j])
            sub.setBounds(bounds)
            sub.setName("+".join(names[j] for j in run))
            k = run[-1] + 1
        space.addSubspace(sub, 1.0)
    return space


class StateSlot(NamedTuple):
    """Where one joint lives in an OMPL state."""

    component: int | None  # subspace of a compound space; None for a plain RealVector space
    index: int  # dimension within the component (or within the RealVector space)
    so2: bool  # the component is an SO2 space (its value is ``state[component].value``)


def state_slots(space) -> tuple[StateSlot, ...]:
    """Where each joint lives in a state of ``space``, one :class:`StateSlot` per joint."""
    if isinstance(space, ob.RealVectorStateSpace):
        return tuple(StateSlot(None, k, False) for k in range(space.getDimension()))
    if not isinstance(space, ob.CompoundStateSpace):
        raise PlanningError("unsupported OMPL state space %s: expected RealVector or Compound" % space.getName())
    out = []
    for c, sub in enumerate(space.getSubspaces()):
        if isinstance(sub, ob.SO2StateSpace):
            out.append(StateSlot(c, 0, True))
        elif isinstance(sub, ob.RealVectorStateSpace):
            out.extend(StateSlot(c, i, False) for i in range(sub.getDimension()))
        else:
            raise PlanningError("unsupported subspace %s in state space %s" % (sub.getName(), space.getName()))
    return tuple(out)


def state_to_q(space, state, joints=None) -> np.ndarray:
    """(n,) float — the joint values in an OMPL ``state`` of ``space``.

    joints : optional ``Chain``/``CSpaceMap``; when given, continuous joints are reported
        in ``[lower, lower + 2π)`` instead of OMPL's SO2 range [-π, π).
    """
    q = np.array([_read_slot(state, slot) for slot in state_slots(space)], dtype=float)
    if joints is not None:
        _, lower, _, wrap = joint_info(joints)
        q[wrap] = lower[wrap] + np.mod(q[wrap] - lower[wrap], TWO_PI)
    return q


def _space_joint_names(space) -> list[str]:
    """The joint names of a space from :func:`state_space`, in joint order (for messages)."""
    if isinstance(space, ob.RealVectorStateSpace):
        return [space.getDimensionName(k) for k in range(space.getDimension())]
    out = []
    for sub in space.getSubspaces():
        if isinstance(sub, ob.SO2StateSpace):
            out.append(sub.getName())
        else:
            out.extend(sub.getDimensionName(i) for i in range(sub.getDimension()))
    return out


def finite_joint_values(q, names, what: str = "joint values") -> np.ndarray:
    """(n,) float — ``q`` as an array; PlanningError naming ``what`` and the joint when it is not a
    vector of len(names) finite numbers."""
    try:
        arr = np.asarray(q, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PlanningError("%s: not a vector of numbers: %r" % (what, q)) from None
    if arr.size != len(names):
        raise PlanningError("%s: %d values for %d joints (%s)" % (what, arr.size, len(names), ", ".join(names)))
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise PlanningError("%s: joint %r = %r is not finite" % (what, names[k], float(arr[k])))
    return arr


def q_to_state(space, q, state=None, *, check: bool = True):
    """Write joint values ``q`` ((n,) float, rad or m) into an OMPL state of ``space``.

    SO2 components receive ``q`` wrapped into [-π, π); RealVector ones receive ``q``
    unchanged. Allocates a state (owned by Python) when ``state`` is None; returns it.
    A non-finite value is a PlanningError naming the joint; ``check=False`` writes the values
    as they are (for testing how the checkers treat such states: they are never valid).
    """
    slots = state_slots(space)
    q = np.asarray(q, dtype=float).reshape(-1)
    if len(q) != len(slots):
        raise PlanningError("%d joint values for a %d-D state space" % (len(q), len(slots)))
    if check and not np.all(np.isfinite(q)):
        finite_joint_values(q, _space_joint_names(space), "state values")
    if state is None:
        state = space.allocState()
    for (c, i, so2), v in zip(slots, q.tolist()):
        if c is None:
            state[i] = v
        elif so2:
            state[c].value = (v + math.pi) % TWO_PI - math.pi
        else:
            state[c][i] = v
    return state


def _read_slot(state, slot):
    c, i, so2 = slot
    if c is None:
        return state[i]
    return state[c].value if so2 else state[c][i]


# -- compiled per-call readers and lookups ------------------------------------

def _capsule(address: int):
    """A PyCapsule around a raw pointer, in the form nanobind accepts for ``void *``."""
    new = ctypes.pythonapi.PyCapsule_New
    new.restype = ctypes.py_object
    new.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_void_p]
    return new(address, b"nb_handle", None)


def _serializer(space, slots):
    """``(ser, cap, buf)`` to read a whole state with one ``space.serialize`` call, or None.

    Compound states cost ~0.1 µs per subscript; ``serialize`` copies all values into a
    buffer in one call. The trick is checked on a probe state and dropped if the wheel
    does not behave as expected.
    """
    try:
        length = space.getSerializationLength()
        if length != 8 * len(slots):
            return None
        buf = ctypes.create_string_buffer(length)
        cap = _capsule(ctypes.addressof(buf))
        probe = space.allocState()
        want = [0.125 * (k + 1) for k in range(len(slots))]
        for slot, v in zip(slots, want):
            c, i, so2 = slot
            if c is None:
                probe[i] = v
            elif so2:
                probe[c].value = v
            else:
                probe[c][i] = v
        space.serialize(cap, probe)
        if list(struct.unpack("<%dd" % len(slots), buf.raw)) != want:
            return None
        return space.serialize, cap, buf
    except Exception:  # any binding difference: fall back to subscripts
        log.debug("state serialisation unavailable; reading states by subscript", exc_info=True)
        return None


def _twin_reader(space, slots):
    """How the compiled objects' state twins read a state of ``space`` (``Grid.on_states``):
    None (``state[k]``, a RealVector state), ``(serialize, capsule, buffer)`` (a compound state),
    or False when they cannot (serialisation unavailable: a generated function reads it)."""
    if slots[0].component is None:
        return None
    return _serializer(space, slots) or False


def _reader_source(space, slots, ns: dict, state: str = "s", var: str = "q") -> list[str]:
    """Source lines that set ``{var}0 .. {var}{n-1}`` from the state ``state`` (entries added to ``ns``)."""
    n = len(slots)
    names = ", ".join("%s%d" % (var, k) for k in range(n)) + ("," if n == 1 else "")
    compound = slots[0].component is not None
    ser = _serializer(space, slots) if (compound or n > 4) else None
    if ser is not None:
        ns["_ser"], ns["_cap"], ns["_buf"] = ser
        if n <= 2:  # two memoryview subscripts beat one struct unpack; from three on, unpack wins
            ns["_mv"] = memoryview(ser[2]).cast("B").cast("d")
            return ["    _ser(_cap, %s)" % state] + ["    %s%d = _mv[%d]" % (var, k, k) for k in range(n)]
        ns["_unpack"] = struct.Struct("<%dd" % n).unpack_from
        return ["    _ser(_cap, %s)" % state, "    %s = _unpack(_buf)" % names]
    lines = []
    for k, (c, i, so2) in enumerate(slots):
        if c is None:
            lines.append("    %s%d = %s[%d]" % (var, k, state, i))
        elif so2:
            lines.append("    %s%d = %s[%d].value" % (var, k, state, c))
        else:
            lines.append("    %s%d = %s[%d][%d]" % (var, k, state, c, i))
    return lines


def _compile(src: str, ns: dict, name: str):
    exec(compile(src, "<cspace_planner.planning.ompl_adapter:%s>" % name, "exec"), ns)
    return ns.pop(name)  # the namespace must not keep the function alive (no cycle)


def _make_reader(space, slots):
    """A function ``read(state) -> tuple`` of the n joint values as stored (SO2 in [-π, π))."""
    ns: dict = {}
    n = len(slots)
    body = _reader_source(space, slots, ns)
    src = "def read(s):\n" + "\n".join(body) + "\n    return (%s)\n" % (
        ", ".join("q%d" % k for k in range(n)) + ("," if n == 1 else ""))
    return _compile(src, ns, "read")


class _Grid:
    """Plain-number views of a map's grid, shared by the compiled lookups."""

    def __init__(self, cmap):
        self.cmap = cmap
        names, lower, upper, wrap = joint_info(cmap)
        self.names = names
        self.n = len(names)
        self.shape = tuple(int(v) for v in cmap.free.shape)
        if len(self.shape) != self.n:
            raise PlanningError("map grid is %d-D but has %d joints" % (len(self.shape), self.n))
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            scale = np.asarray(self.shape) / (upper - lower)
        for k in range(self.n):
            if not (math.isfinite(lower[k]) and math.isfinite(upper[k]) and lower[k] < upper[k]
                    and math.isfinite(scale[k]) and scale[k] > 0 and self.shape[k] >= 1):
                raise PlanningError("map joint %r: limits [%r, %r] over %d cells are not a usable grid axis (finite "
                                    "limits, lower < upper, a finite cell width)"
                                    % (names[k], float(lower[k]), float(upper[k]), self.shape[k]))
        self.lower = tuple(float(v) for v in lower)
        self.upper = tuple(float(v) for v in upper)
        self.wrap = tuple(bool(v) for v in wrap)
        self.scale = tuple(float(v) for v in scale)
        self.strides = tuple(int(np.prod(self.shape[k + 1:], dtype=np.int64)) for k in range(self.n))
        self.shape_arr = np.asarray(self.shape, dtype=np.int64)
        self.strides_arr = np.asarray(self.strides, dtype=np.int64)
        self.flat = np.ascontiguousarray(cmap.free, dtype=bool).reshape(-1)

    def table(self):
        """The free bits as a tuple of bools (fast to index) or, for big grids, bytes (cached)."""
        flat = self.flat
        if flat.size <= _TUPLE_TABLE_MAX:
            return map_cached(self.cmap, "tuple_table", lambda: tuple(flat.tolist()))
        return map_cached(self.cmap, "bytes_table", lambda: bytes(flat.view(np.uint8)))

    def cell_free_scalar(self, q) -> bool:
        """``CSpaceMap.is_free`` for one configuration, in plain Python."""
        lin = 0
        for k in range(self.n):
            x = q[k]
            if not math.isfinite(x):
                return False
            lo = self.lower[k]
            if self.wrap[k]:
                x = lo + (x - lo) % TWO_PI
            if x < lo or x > self.upper[k]:
                return False
            i = min(max(math.floor((x - lo) * self.scale[k]), 0), self.shape[k] - 1)
            lin += i * self.strides[k]
        return bool(self.flat[lin])


def _make_is_valid(space, slots, grid: _Grid):
    """Compile ``isValid(state) -> bool`` specialised to this map and state layout.

    With the compiled lookup (``cspace_planner._gridcheck``, built at install when a C
    compiler is there) the compiled lookup's state twin is returned itself: it reads the
    state in C (``state[k]``, or one ``serialize`` call on compound spaces), with no Python
    frame per check; where serialisation is unavailable a generated function reads the
    joint values and makes one call. Without the compiled lookup:

    Fast path: read the values, then per joint one subtract, multiply, ``floor`` and a
    dict lookup (joint cell index -> offset into the flat table; a missing key means
    outside the grid, which raises, so there is no bounds test), one table read.
    Anything unusual (outside the limits, exactly on the upper limit, NaN) raises and
    goes to the exact scalar path.
    """
    ext = backend.active("gridcheck")
    if ext is not None and grid.n <= 8:
        compiled = map_cached(grid.cmap, "compiled_grid", lambda: ext.Grid(
            grid.lower, grid.upper, grid.shape, grid.wrap, bytes(grid.flat.view(np.uint8))))
        reader = _twin_reader(space, slots)
        if reader is not False:  # the compiled lookup reads the state itself
            return compiled.on_states(reader)
        ns = {"_g": compiled}
        body = _reader_source(space, slots, ns)
        src = "def isValid(s):\n" + "\n".join(body) + "\n    return _g(%s)\n" % ", ".join(
            "q%d" % k for k in range(grid.n))
        return _compile(src, ns, "isValid")
    read = _make_reader(space, slots)
    ns = {"floor": math.floor, "_slow": lambda s: grid.cell_free_scalar(read(s))}
    table = grid.table()
    ns["_tab"] = table
    body = _reader_source(space, slots, ns)
    terms = []
    for k in range(grid.n):
        ns["_d%d" % k] = {i: i * grid.strides[k] for i in range(grid.shape[k])}
        lo, sc = repr(grid.lower[k]), repr(grid.scale[k])
        if grid.wrap[k] and not (slots[k].so2 and grid.lower[k] == -math.pi):
            # the same float operations as CSpaceMap._wrapped and cell_of
            terms.append("_d%d[floor(((q%d - %s) %% %r + %s - %s) * %s)]" % (k, k, lo, TWO_PI, lo, lo, sc))
        else:
            # SO2 values lie in [-pi, pi) = [lower, upper): no mod needed (others raise KeyError
            # and take the exact path); equal to CSpaceMap's cell up to one rounding at a boundary
            terms.append("_d%d[floor((q%d - %s) * %s)]" % (k, k, lo, sc))
    look = " + ".join(terms)
    if isinstance(table, bytes):
        ns["_FT"] = (False, True)
        expr = "_FT[_tab[%s]]" % look
    else:
        expr = "_tab[%s]" % look
    src = ("def isValid(s):\n" + "\n".join(body) + "\n    try:\n        return " + expr +
           "\n    except (KeyError, ValueError, OverflowError):\n        return _slow(s)\n")
    return _compile(src, ns, "isValid")


def _space_and_grid(si, cmap):
    """``(space, slots, grid)`` of a space information and a map, checked to match."""
    space = si.getStateSpace()
    slots = state_slots(space)
    grid = _Grid(cmap)
    if len(slots) != grid.n:
        raise PlanningError("state space has %d dimensions, the map %d joints" % (len(slots), grid.n))
    return space, slots, grid


class CSpaceValidityChecker(ob.StateValidityChecker):
    """OMPL state validity from a ``CSpaceMap``: quantise the state, read one bit.

    si : ob.SpaceInformation — its state space must be :func:`state_space` of the map
        (RealVector, Compound with SO2 parts, or the RealVector cover)
    cmap : CSpaceMap
    A state is valid iff ``cmap.is_free`` of its joint values (continuous joints mod
    2π; outside the limits, NaN or inf: invalid). O(1): no kinematics, no geometry.
    Holds no reference to ``si``; on compound spaces it holds the state space's
    ``serialize`` method to read a state in one call.
    """

    def __init__(self, si, cmap):
        super().__init__(si)
        space, slots, grid = _space_and_grid(si, cmap)
        fast = _make_is_valid(space, slots, grid)
        self._is_valid = fast
        self.isValid = fast  # found first by the trampoline: no bound-method call

    def isValid(self, state) -> bool:  # noqa: D102 (documented on the class)
        return self._is_valid(state)


def validity_function(si, cmap):
    """The test of :class:`CSpaceValidityChecker` as a plain function ``state -> bool``.

    For ``si.setStateValidityChecker(fn)``: OMPL then calls it without the subclass
    trampoline's attribute lookup, about 0.05 µs less per check (measured). Holds no
    reference to ``si``.
    """
    return _make_is_valid(*_space_and_grid(si, cmap))


# -- exact voxel traversal ----------------------------------------------------

def _t_segment(grid: _Grid, q0, q1, short_way: bool):
    """Cell-unit start ``t0`` and end ``t1`` ((n,) float) of the motion q0 -> q1.

    Continuous joints: the start taken mod 2π as in ``CSpaceMap``; the displacement
    the short way round (as OMPL's SO2 interpolation: kept when |Δ| <= π) when
    ``short_way``, else the plain difference (the cover space's straight line).
    """
    t0 = np.empty(grid.n)
    t1 = np.empty(grid.n)
    for k in range(grid.n):
        a, b = float(q0[k]), float(q1[k])
        lo, sc = grid.lower[k], grid.scale[k]
        if grid.wrap[k]:
            delta = b - a
            if short_way and (delta > math.pi or delta < -math.pi):
                delta = delta - TWO_PI if delta > 0.0 else delta + TWO_PI
            t0[k] = ((a - lo) % TWO_PI + lo - lo) * sc
            t1[k] = t0[k] + delta * sc
        else:
            t0[k] = (a - lo) * sc
            t1[k] = (b - lo) * sc
    return t0, t1


def _first_last(t0: float, t1: float) -> tuple[int, int]:
    """Cells (unwrapped indices) holding the first and last open piece of one axis's motion."""
    d = t1 - t0
    if d > 0.0:
        c0 = math.floor(t0)
        return c0, max(c0, math.ceil(t1) - 1)
    if d < 0.0:
        c0 = math.ceil(t0) - 1
        return c0, min(c0, math.floor(t1))
    c0 = math.floor(t0)
    return c0, c0


def _traverse(t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """Every cell (unwrapped indices, (k, n) int64) an open piece of the segment lies in.

    The segment is ``t0 + u (t1 - t0)``, u in [0, 1], in cell units. Amanatides–Woo with the
    crossing parameters of all axes merged and sorted; crossings of several axes
    closer than ``_TIE_TOL`` (through an edge or corner, up to round-off) add every
    cell of the tied box, so a corner clip is never missed. Axes with ``d == 0``
    keep ``floor(t0)``; callers handle a stationary coordinate on a cell boundary.
    Cells come in traversal order, tie boxes appended at the end.
    """
    n = len(t0)
    d = t1 - t0
    fl = [_first_last(float(t0[k]), float(t1[k])) for k in range(n)]
    first = np.array([f for f, _ in fl], dtype=np.int64)
    counts = np.array([abs(l - f) for f, l in fl], dtype=np.int64)
    m = int(counts.sum())
    if m == 0:
        return first[None, :]
    sign = np.where(d > 0, 1, -1)
    ax = np.repeat(np.arange(n), counts)
    j = np.arange(m) - np.repeat(np.cumsum(counts) - counts, counts)  # crossing number along its axis
    s_ax = sign[ax]
    u = (first[ax] + s_ax * j + (s_ax > 0) - t0[ax]) / d[ax]
    order = np.argsort(u, kind="stable")
    u, ax, s_ax = u[order], ax[order], s_ax[order]
    steps = np.zeros((m, n), dtype=np.int64)
    steps[np.arange(m), ax] = s_ax
    cells = np.empty((m + 1, n), dtype=np.int64)
    cells[0] = first
    np.cumsum(steps, axis=0, out=cells[1:])
    cells[1:] += first
    tied = np.flatnonzero(np.diff(u) <= _TIE_TOL)
    if tied.size == 0:
        return cells
    extra = []
    starts = tied[np.r_[True, np.diff(tied) > 1]]  # groups of consecutive tied crossings
    for g0 in starts:
        g1 = g0 + 1
        while g1 < m - 1 and u[g1 + 1] - u[g1] <= _TIE_TOL:
            g1 += 1
        before = cells[g0]  # the cell before crossing g0
        group = steps[g0:g1 + 1]
        for mask in product((0, 1), repeat=len(group)):
            extra.append(before + np.asarray(mask) @ group)
    return np.vstack([cells, np.asarray(extra, dtype=np.int64)])


def _alternatives(grid: _Grid, t0: np.ndarray, t1: np.ndarray):
    """Yield the cells (wrapped indices) of the segment, once per way of placing it.

    A joint that does not move and sits exactly on a cell boundary puts the whole
    segment in the closed cells on both sides: two alternatives per such joint (the
    segment is certified if one alternative is all free). Otherwise one alternative.
    """
    base = _traverse(t0, t1)
    on_face = [k for k in range(grid.n) if t1[k] == t0[k] and math.floor(t0[k]) == t0[k]]
    wrapped = [k for k in range(grid.n) if grid.wrap[k]]
    for choice in product((0, -1), repeat=len(on_face)):
        cells = base.copy() if (on_face or wrapped) else base
        for k, off in zip(on_face, choice):
            cells[:, k] += off
        for k in wrapped:
            cells[:, k] %= grid.shape[k]
        yield cells


def _cells_free(grid: _Grid, cells: np.ndarray) -> bool:
    if cells.min() < 0 or np.any(cells >= grid.shape_arr):
        return False
    return bool(grid.flat[cells @ grid.strides_arr].all())


def _walk_refusal(grid: _Grid, t0: np.ndarray, t1: np.ndarray):
    """Why the traversal of ``t0 -> t1`` is not walked (None: walk it)."""
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        return "non-finite joint values"
    bounded = ~np.asarray(grid.wrap, bool)
    N = grid.shape_arr
    if np.any(bounded & ((np.minimum(t0, t1) < 0) | (np.maximum(t0, t1) > N))):
        return "the motion leaves the joint limits"
    if float(np.abs(t1 - t0).sum()) > _MAX_WALK:
        return "the motion crosses more than %d cells" % _MAX_WALK
    return None


def _free_t(grid: _Grid, t0: np.ndarray, t1: np.ndarray) -> bool:
    if _walk_refusal(grid, t0, t1) is not None:
        return False  # outside the limits, or refused as too long: not certified
    return any(_cells_free(grid, cells) for cells in _alternatives(grid, t0, t1))


def cells_on_segment(cmap, q0, q1, *, short_way: bool = True) -> list[np.ndarray]:
    """The grid cells the straight motion ``q0 -> q1`` passes through (exact traversal).

    cmap : CSpaceMap
    q0, q1 : (n,) float — URDF joint values, rad or m
    short_way : continuous joints move the short way round (|Δ| <= π, as OMPL's SO2
        interpolation); False: linearly in the given (unwrapped) values
    returns a list of (k, n) int64 arrays of cell indices (continuous joints mod N;
        indices outside ``[0, N)`` on other joints mean the motion leaves the limits).
        Usually one array. When some joint does not move and lies exactly on a cell
        boundary, the segment lies in the closed cells on both sides and there is one
        array per choice of side. Where the segment passes exactly through a cell edge
        or corner (crossings tied within 1e-12), every cell around it is listed. The
        motion is certified iff, for some array, every cell is inside the grid and free.
        Cells are unique and sorted.
    A non-finite joint value, or a motion of more than 10^7 cell crossings: PlanningError.
    """
    grid = _Grid(cmap)
    q0 = finite_joint_values(q0, grid.names, "motion start")
    q1 = finite_joint_values(q1, grid.names, "motion end")
    t0, t1 = _t_segment(grid, q0, q1, short_way)
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        raise PlanningError("the motion %s -> %s is too far outside the joint limits" % (list(q0), list(q1)))
    if float(np.abs(t1 - t0).sum()) > _MAX_WALK:
        raise PlanningError("the motion %s -> %s crosses more than %d cells" % (list(q0), list(q1), _MAX_WALK))
    return [np.unique(cells, axis=0) for cells in _alternatives(grid, t0, t1)]


def segment_is_free(cmap, q0, q1, *, short_way: bool = True) -> bool:
    """True when every point of the straight motion ``q0 -> q1`` lies in a free closed cell.

    See :func:`cells_on_segment` for the arguments. A motion of more than ``_MAX_WALK``
    (10^7) cell crossings (many turns of a continuous joint in the cover space): False.
    A non-finite joint value: PlanningError naming the joint.
    """
    grid = _Grid(cmap)
    q0 = finite_joint_values(q0, grid.names, "motion start")
    q1 = finite_joint_values(q1, grid.names, "motion end")
    t0, t1 = _t_segment(grid, q0, q1, short_way)
    return _free_t(grid, t0, t1)


def path_is_certified(cmap, path, *, short_way: bool = True) -> bool:
    """True when every segment of ``path`` ((m, n) float, joint values) passes :func:`segment_is_free`:
    the motion validator's walk (compiled when built), the numpy traversal for what it leaves.
    A path that is not an (m, n) array: False; a non-finite value: PlanningError naming the row
    and the joint."""
    try:
        path = np.asarray(path, dtype=float)
    except (TypeError, ValueError):
        return False
    grid = _Grid(cmap)
    if path.ndim != 2 or path.shape[1] != grid.n or len(path) == 0:
        return False
    if not np.all(np.isfinite(path)):
        row = int(np.flatnonzero(~np.all(np.isfinite(path), axis=1))[0])
        finite_joint_values(path[row], grid.names, "path row %d" % row)
    if len(path) == 1:
        return grid.cell_free_scalar(path[0].tolist())
    walker = _compiled_walker(grid, short_way)
    for a, b in zip(path[:-1], path[1:]):
        verdict = None if walker is None else walker(*a.tolist(), *b.tolist())
        if verdict is None:  # a tie, a joint at rest on a cell boundary, a long motion: exactly, in numpy
            t0, t1 = _t_segment(grid, a, b, short_way)
            verdict = _free_t(grid, t0, t1)
        if not verdict:
            return False
    return True


def _compiled_walker(grid: _Grid, short_way: bool):
    """The compiled cell walk of the map (``_gridcheck.Walker``, one per map and interpolation),
    or None without the extension or beyond 8 joints."""
    ext = backend.active("gridcheck")
    if ext is None or grid.n > 8:
        return None
    return map_cached(grid.cmap, "compiled_walker_%d" % short_way, lambda: ext.Walker(
        grid.lower, grid.upper, grid.shape, grid.wrap, bytes(grid.flat.view(np.uint8)),
        short_way, _TIE_TOL, _MAX_WALK))


def _make_check_motion(space, slots, grid: _Grid, short_way: bool):
    """Compile ``checkMotion(s1, s2) -> bool``: the exact traversal, unrolled per joint.

    Per joint: the first and last cell, the direction, and the parameter of the next
    boundary crossing (computed from its index, not accumulated). A motion that leaves
    the limits is rejected before walking. The walk (Amanatides–Woo) takes the joint
    with the smallest next crossing, steps its cell and the flat-table index, reads one
    entry. Ties (crossings within ``_TIE_TOL``), a joint at rest exactly on a cell
    boundary, and motions of more than ``_FAST_MAX_CROSSINGS`` crossings go to the
    numpy traversal, which decides them exactly (ties conservatively). With the compiled
    extension the same walk runs in C (``_gridcheck.Walker``), with the same fallbacks; its
    state twin is returned itself (it reads the states in C, as the lookup's does, and calls
    the numpy traversal for the motions it leaves).
    """
    n = grid.n
    ns = {"floor": math.floor, "ceil": math.ceil, "INF": float("inf"), "_tab": grid.table()}

    def slow(a, b):
        t0, t1 = _t_segment(grid, a, b, short_way)
        return _free_t(grid, t0, t1)

    walker = _compiled_walker(grid, short_way)
    if walker is not None:
        reader = _twin_reader(space, slots)
        if reader is not False:  # the walk reads the states itself; the slow path in Python
            read = _make_reader(space, slots)
            return walker.on_states(lambda s1, s2: slow(read(s1), read(s2)), reader)
    ns["_slow"] = slow
    lines = ["def checkMotion(s1, s2):"]
    lines += _reader_source(space, slots, ns, state="s1", var="a")
    lines += _reader_source(space, slots, ns, state="s2", var="b")
    A = "(%s,)" % ", ".join("a%d" % k for k in range(n))
    B = "(%s,)" % ", ".join("b%d" % k for k in range(n))
    slow_call = "return _slow(%s, %s)" % (A, B)
    if walker is not None:
        ns["_w"] = walker
        lines += ["    r = _w(%s, %s)" % (A[1:-2], B[1:-2]),
                  "    if r is None:", "        " + slow_call, "    return r"]
        return _compile("\n".join(lines) + "\n", ns, "checkMotion")
    lines.append("    try:")
    for k in range(n):
        lo, sc, N = repr(grid.lower[k]), repr(grid.scale[k]), grid.shape[k]
        body = []
        if grid.wrap[k]:
            t0 = "((a{k} - {lo}) % {tp!r} + {lo} - {lo}) * {sc}".format(k=k, lo=lo, tp=TWO_PI, sc=sc)
            body.append("t0_%d = %s" % (k, t0))
            if short_way:
                body += ["dl = b%d - a%d" % (k, k),
                         "if dl > %r:" % math.pi, "    dl -= %r" % TWO_PI,
                         "elif dl < %r:" % -math.pi, "    dl += %r" % TWO_PI,
                         "t1_%d = t0_%d + dl * %s" % (k, k, sc)]
            else:
                body.append("t1_%d = t0_%d + (b%d - a%d) * %s" % (k, k, k, k, sc))
        else:
            body += ["t0_%d = (a%d - %s) * %s" % (k, k, lo, sc), "t1_%d = (b%d - %s) * %s" % (k, k, lo, sc)]
        body += ["d%d = t1_%d - t0_%d" % (k, k, k),
                 "if d%d > 0.0:" % k,
                 "    c%d = floor(t0_%d)" % (k, k),
                 "    r%d = ceil(t1_%d) - 1 - c%d" % (k, k, k),
                 "    st%d = 1" % k, "    of%d = 1" % k,
                 "elif d%d < 0.0:" % k,
                 "    c%d = ceil(t0_%d) - 1" % (k, k),
                 "    r%d = c%d - floor(t1_%d)" % (k, k, k),
                 "    st%d = -1" % k, "    of%d = 0" % k,
                 "elif d%d == 0.0:" % k,
                 "    c%d = floor(t0_%d)" % (k, k),
                 "    if c%d == t0_%d:" % (k, k), "        " + slow_call,
                 "    r%d = 0" % k, "    st%d = 0" % k, "    of%d = 0" % k,
                 "else:",
                 "    return False  # NaN",
                 "if r%d > 0:" % k,
                 "    nx%d = (c%d + of%d - t0_%d) / d%d" % (k, k, k, k, k),
                 "else:",
                 "    r%d = 0" % k, "    nx%d = INF" % k]
        if grid.wrap[k]:
            body.append("w%d = c%d %% %d" % (k, k, N))
        else:
            body += ["if c%d < 0 or c%d >= %d or c%d + st%d * r%d < 0 or c%d + st%d * r%d >= %d:"
                     % (k, k, N, k, k, k, k, k, k, N),
                     "    return False  # leaves the joint limits"]
        lines += ["        " + x for x in body]
    lines += ["    except (ValueError, OverflowError):  # NaN or inf", "        return False"]
    idx = ["%s * %d" % ("w%d" % k if grid.wrap[k] else "c%d" % k, grid.strides[k]) for k in range(n)]
    lines += ["    if %s > %d:" % (" + ".join("r%d" % k for k in range(n)), _FAST_MAX_CROSSINGS),
              "        " + slow_call,
              "    lin = " + " + ".join(idx),
              "    if not _tab[lin]:", "        return False",
              "    while True:"]
    for k in range(n):
        cond = " and ".join("nx%d <= nx%d" % (k, j) for j in range(k + 1, n))
        head = ("if %s:" % cond) if k == 0 and n > 1 else ("elif %s:" % cond if k < n - 1 else "else:")
        if n == 1:
            head = "if True:"
        step = ["u = nx%d" % k, "if u == INF:", "    return True"]
        others = [j for j in range(n) if j != k]
        if others:
            step += ["if %s:" % " or ".join("nx%d - u <= %r" % (j, _TIE_TOL) for j in others),
                     "    " + slow_call]
        step.append("c%d += st%d" % (k, k))
        if grid.wrap[k]:
            step += ["w = c%d %% %d" % (k, grid.shape[k]),
                     "lin += (w - w%d) * %d" % (k, grid.strides[k]), "w%d = w" % k]
        else:
            step.append("lin += st%d * %d" % (k, grid.strides[k]))
        step += ["if not _tab[lin]:", "    return False",
                 "r%d -= 1" % k,
                 "nx%d = (c%d + of%d - t0_%d) / d%d if r%d else INF" % (k, k, k, k, k, k)]
        lines.append("        " + head)
        lines += ["            " + x for x in step]
    return _compile("\n".join(lines) + "\n", ns, "checkMotion")


class CSpaceMotionValidator(ob.MotionValidator):
    """OMPL motion validity from a ``CSpaceMap``, exact at the map's resolution.

    si : ob.SpaceInformation — state space from :func:`state_space` of the map
    cmap : CSpaceMap
    ``checkMotion(s1, s2)`` is True iff every point of the motion, interpolated as the
    space interpolates (continuous joints the short way round on SO2 axes, linearly in
    the RealVector cover), lies in a free closed cell: an exact voxel traversal, not
    sampling. Motions of more than 10^7 cell crossings are refused (False). The
    ``lastValid`` overload is not served by the bindings (planners get True/False
    only). Holds no reference to ``si``.
    """

    def __init__(self, si, cmap):
        super().__init__(si)
        space, slots, grid = _space_and_grid(si, cmap)
        short_way = any(slot.so2 for slot in slots)
        fast = _make_check_motion(space, slots, grid, short_way)
        self._check = fast
        self.checkMotion = fast

    def checkMotion(self, s1, s2) -> bool:  # noqa: D102 (documented on the class)
        return self._check(s1, s2)

