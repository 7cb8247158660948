"""The OMPL adapter: serves a ``CSpaceMap`` or a ``LevelTree`` to OMPL.

This module owns the correspondence between URDF joint values and OMPL states
(``state_space``, ``state_to_q``, ``q_to_state``), the O(1) bitmap
``CSpaceValidityChecker`` (and its plain-function form ``validity_function``), the
exact voxel-traversal ``CSpaceMotionValidator``, and the pure traversal functions
they rest on (``cells_on_segment``, ``segment_is_free``, ``path_is_certified``).
``plan`` and ``PlanResult`` live in :mod:`cspace_planner.planning.planner`. Whether
the compiled lookup and walk (``_gridcheck``) or their Python forms are used is
chosen by :mod:`cspace_planner.backend`; the Python forms are ordinary closures, one
for every joint count (:func:`_python_is_valid`, :func:`_walk_n`).

Maps that answer cell by cell. A level tree (``engine.tree.LevelTree``; duck-typed: a map
with ``cell_free`` and no ``free`` array, :func:`is_lazy_map`) has no bit grid to read. With the
compiled extension, the validity checker is the state twin of the tree's compiled lookup
(``tree.compiled_lookup()``) and the motion validator a compiled walker over the tree's compiled
rows (``tree.compiled_rows()``): each cell descends the tree in C, and only a row the tree has
not computed yet calls back into Python (the tree computes and memoises it). Without it (or for
a duck-typed map without those methods) the validity test is the cell of the state's joint
values answered by ``cell_free``, and the motion validator runs the same walk and traversal
as for a dense map (:func:`_walk_n`, :func:`_traverse`, :func:`_alternatives`) with each cell
answered by ``cell_free`` (:class:`_CellTable`); the same answers, in Python.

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
interpreter exit). The per-call functions are stored as instance attributes, which
nanobind's trampoline finds before the class method (no bound-method call); the
class methods give the same answers and are used if a binding looks the
method up on the type instead.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import math
import operator
import struct
import weakref
from collections.abc import Callable
from itertools import product
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from ompl import base as ob

from .. import backend
from ..engine.cmap import CSpaceMap, cell_of_values
from ..errors import PlanningError
from ..model.geometry import TWO_PI

if TYPE_CHECKING:  # for the annotations only
    from numpy.typing import ArrayLike

    from ..engine.tree import LevelTree
    from ..model.chain import Chain

log = logging.getLogger(__name__)

_TIE_TOL = 1e-12  # crossings closer than this (in segment parameter) count as simultaneous
_FAST_MAX_CROSSINGS = 2000  # the Python walk hands motions of more cell crossings to the numpy traversal
_MAX_WALK = 10**7  # cell crossings; longer motions (many turns of a continuous joint) are not certified
_TUPLE_TABLE_MAX = 1 << 15  # cells; larger grids use a bytes table (1 byte per cell: fewer cache misses)


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def map_cached(cmap, kind: str, build):
    """``build()`` once per map: cached on the map object (weakly) under ``kind``.

    A ``CSpaceMap`` never changes (its free bits are a read-only snapshot), and a map that
    answers cell by cell (:func:`is_lazy_map`, a level tree) gives every cell the same answer
    each time it is asked, so their entries are keyed by the map alone; any other object with
    a ``free`` array (duck-typed maps) is keyed by a digest of its bits, so bits changed in
    place are recomputed. Used for lookup tables and component labels.
    """
    if isinstance(cmap, CSpaceMap) or is_lazy_map(cmap):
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


def is_lazy_map(cmap) -> bool:
    """Whether ``cmap`` answers cell by cell instead of holding a bit grid.

    Parameters
    ----------
    cmap : object
        A map: a ``CSpaceMap`` (or any object with a ``free`` array), or a level tree.

    Returns
    -------
    bool
        True for an object with ``cell_free`` (one cell index -> bool) and no ``free`` array,
        such as ``engine.tree.LevelTree``, whose rows are computed on first use.
    """
    return not hasattr(cmap, "free") and callable(getattr(cmap, "cell_free", None))


def cell_is_free(cmap, cell) -> bool:
    """Whether the cell ``cell`` (n ints inside the grid) of a dense map or a level tree is
    certified free: ``cmap.free[cell]``, or ``cmap.cell_free(cell)`` for a map that answers cell
    by cell (:func:`is_lazy_map`)."""
    if is_lazy_map(cmap):
        return bool(cmap.cell_free(tuple(cell)))
    return bool(cmap.free[tuple(cell)])


# -- joints and state spaces -------------------------------------------------


class JointInfo(NamedTuple):
    """The joints of a chain or map, as :func:`joint_info` reads them."""

    names: tuple[str, ...]
    lower: np.ndarray  # (n,) float, rad or m
    upper: np.ndarray  # (n,) float, rad or m
    wrap: np.ndarray  # (n,) bool: continuous joints


def joint_info(joints) -> JointInfo:
    """``(names, lower, upper, wrap)`` of a ``Chain`` or ``CSpaceMap`` (duck-typed).

    joints : anything with ``joint_names``, ``lower``, ``upper`` and either ``wrap``
        ((n,) bool) or ``kinds`` (JointKind; CONTINUOUS wraps)
    returns a :class:`JointInfo`: names (n str), lower, upper ((n,) float, rad or m),
        wrap ((n,) bool). PlanningError for a continuous joint whose range is not one turn.
        For a ``CSpaceMap`` or a level tree it is made once per map, its arrays read-only.
    """
    if isinstance(joints, CSpaceMap) or is_lazy_map(joints):
        return map_cached(joints, "joint_info", lambda: _read_only(_joint_info(joints)))
    return _joint_info(joints)


def _read_only(info: JointInfo) -> JointInfo:
    arrays = [np.array(a) for a in info[1:]]
    for a in arrays:
        a.flags.writeable = False
    return JointInfo(info.names, *arrays)


def _joint_info(joints) -> JointInfo:
    names = tuple(joints.joint_names)
    lower = np.asarray(joints.lower, dtype=float).reshape(len(names))
    upper = np.asarray(joints.upper, dtype=float).reshape(len(names))
    wrap = getattr(joints, "wrap", None)
    if wrap is None:
        wrap = [getattr(k, "name", str(k)).upper() == "CONTINUOUS" for k in joints.kinds]
    wrap = np.asarray(wrap, dtype=bool).reshape(len(names))
    for k in np.flatnonzero(wrap):
        if abs(upper[k] - lower[k] - TWO_PI) > 1e-9:
            raise PlanningError(
                "joint %r is continuous but its range [%g, %g] does not span 2 pi; an SO(2) "
                "axis needs exactly one turn" % (names[k], lower[k], upper[k])
            )
    return JointInfo(names, lower, upper, wrap)


def state_space(joints: Chain | CSpaceMap | LevelTree, *, cover_turns: int | None = None) -> ob.StateSpace:
    """The OMPL state space of a chain or map, one dimension per joint in joint order.

    Parameters
    ----------
    joints : Chain, CSpaceMap or LevelTree
        Anything with ``joint_names``, ``lower``, ``upper`` and ``wrap`` or ``kinds``
        (see :func:`joint_info`).
    cover_turns : int, optional
        K >= 0 unrolls every continuous joint into a RealVector dimension over
        ``[lower - 2πK, upper + 2πK]`` (a covering space: straight lines there are
        linear in the joint value, and a validity check takes the value mod 2π). For
        planners whose samplers need a RealVector space.

    Returns
    -------
    ompl.base.StateSpace
        Without continuous joints (or with ``cover_turns``) a ``RealVectorStateSpace``
        with the joint limits as bounds, dimension k named after joint k. Otherwise a
        ``CompoundStateSpace`` whose subspaces, in joint order, are one
        ``RealVectorStateSpace`` per run of consecutive non-wrapping joints and one
        ``SO2StateSpace`` per continuous joint (weights 1; OMPL sums the subspace
        distances). SO2 values lie in [-π, π); read and write states with
        :func:`state_to_q` / :func:`q_to_state`.

    Raises
    ------
    PlanningError
        A continuous joint whose range does not span exactly 2π.

    Examples
    --------
    >>> import numpy as np
    >>> from cspace_planner import CSpaceMap
    >>> from cspace_planner.planning.ompl_adapter import state_space
    >>> arm = CSpaceMap(np.ones((4, 4), bool), ["a", "b"], [-1.0, 0.0], [1.0, 2.0])
    >>> space = state_space(arm)
    >>> type(space).__name__, space.getDimension(), space.getDimensionName(1)
    ('RealVectorStateSpace', 2, 'b')
    >>> turn = CSpaceMap(np.ones((4, 4), bool), ["th", "x"], [-np.pi, 0.0], [np.pi, 1.0], wrap=[True, False])
    >>> [type(sub).__name__ for sub in state_space(turn).getSubspaces()]
    ['SO2StateSpace', 'RealVectorStateSpace']
    >>> state_space(turn, cover_turns=1).getBounds().high[0] == 3 * np.pi
    True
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


def state_to_q(space: ob.StateSpace, state, joints: Chain | CSpaceMap | LevelTree | None = None) -> np.ndarray:
    """The joint values held in an OMPL state.

    Parameters
    ----------
    space : ompl.base.StateSpace
        A space from :func:`state_space`.
    state : ompl.base.State
        A state of ``space``.
    joints : Chain or CSpaceMap, optional
        When given, continuous joints are reported in ``[lower, lower + 2π)`` instead of
        OMPL's SO2 range [-π, π).

    Returns
    -------
    (n,) float
        The joint values, rad or m, in joint order.

    Raises
    ------
    PlanningError
        ``space`` is not a RealVector space or a compound of RealVector and SO2 spaces.

    Examples
    --------
    >>> import numpy as np
    >>> from cspace_planner import CSpaceMap
    >>> from cspace_planner.planning.ompl_adapter import q_to_state, state_space, state_to_q
    >>> turn = CSpaceMap(np.ones((4, 4), bool), ["th", "x"], [0.0, 0.0], [2 * np.pi, 1.0], wrap=[True, False])
    >>> space = state_space(turn)
    >>> state = q_to_state(space, [4.0, 0.5])
    >>> state_to_q(space, state).round(4).tolist()  # SO2 values lie in [-pi, pi)
    [-2.2832, 0.5]
    >>> state_to_q(space, state, turn).round(4).tolist()  # in the joint's own range
    [4.0, 0.5]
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


def q_to_state(space: ob.StateSpace, q: ArrayLike, state=None, *, check: bool = True):
    """Write joint values into an OMPL state.

    Parameters
    ----------
    space : ompl.base.StateSpace
        A space from :func:`state_space`.
    q : (n,) float
        Joint values, rad or m, in joint order. SO2 components receive them wrapped into
        [-π, π); RealVector components receive them unchanged.
    state : ompl.base.State, optional
        The state to write into; by default a new state of ``space`` (owned by Python).
    check : bool
        Refuse non-finite values. ``check=False`` writes them as they are (for testing how
        the checkers treat such states: they are never valid).

    Returns
    -------
    ompl.base.State
        ``state``, or the new state.

    Raises
    ------
    PlanningError
        ``q`` does not have one value per dimension of ``space``; with ``check``, a value
        is not finite (naming the joint); ``space`` is not a space :func:`state_space` makes.

    Examples
    --------
    >>> import numpy as np
    >>> from cspace_planner import CSpaceMap
    >>> from cspace_planner.planning.ompl_adapter import q_to_state, state_space
    >>> space = state_space(CSpaceMap(np.ones((4, 4), bool), ["a", "b"], [-1.0, 0.0], [1.0, 2.0]))
    >>> state = q_to_state(space, [0.25, 1.5])
    >>> state[0], state[1]
    (0.25, 1.5)
    >>> q_to_state(space, [0.25, float("nan")])
    Traceback (most recent call last):
    ...
    cspace_planner.errors.PlanningError: state values: joint 'b' = nan is not finite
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


def state_serializer(space, slots):
    """``(ser, cap, buf)`` to read a whole state with one ``space.serialize`` call, or None.

    A compound state is read one subscript per value; ``serialize`` copies all values
    into a buffer in one call. The trick is checked on a probe state and dropped if the
    wheel does not behave as expected (and a test replaces this function to play such a wheel).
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
    or False when they cannot (serialisation unavailable: a Python function reads it)."""
    if slots[0].component is None:
        return None
    return state_serializer(space, slots) or False


class _StateReader(NamedTuple):
    """How the Python checkers read a state's joint values: ``values(state)`` when ``serialize``
    is None, else ``serialize(cap, state)`` then ``values(buf)``; either gives the n values."""

    serialize: Callable | None  # the state space's serialize method, or None
    cap: object  # the capsule around ``buf`` that ``serialize`` writes into (None without it)
    buf: object  # the ctypes buffer of n doubles (None without ``serialize``)
    values: Callable  # state (or buffer) -> the n joint values as stored (SO2 values in [-π, π))


def _state_reader(space, slots) -> _StateReader:
    """The fastest way to read a state of ``space``: compound states and states of more than 4
    joints with one ``serialize`` call when the wheel supports it (:func:`state_serializer`),
    RealVector states by subscripts (one ``operator.itemgetter`` call), others joint by joint."""
    n = len(slots)
    compound = slots[0].component is not None
    ser = state_serializer(space, slots) if (compound or n > 4) else None
    if ser is not None:
        return _StateReader(*ser, struct.Struct("<%dd" % n).unpack_from)
    if compound:
        return _StateReader(None, None, None, _compound_values(slots))
    return _StateReader(None, None, None, operator.itemgetter(*range(n)) if n > 1 else lambda s: (s[0],))


def _compound_values(slots) -> Callable:
    """``values(state)``: the joint values of a compound state, read slot by slot in C (the
    component of every slot with one ``itemgetter`` call, then ``.value`` or ``[index]`` of each)."""
    getters = tuple(operator.attrgetter("value") if slot.so2 else operator.itemgetter(slot.index) for slot in slots)
    if len(slots) == 1:
        (get,), component = getters, slots[0].component
        return lambda s: (get(s[component]),)
    components, call = operator.itemgetter(*[slot.component for slot in slots]), operator.call
    return lambda s: tuple(map(call, getters, components(s)))


def _make_reader(space, slots) -> Callable:
    """``read(state)``: the n joint values as stored (SO2 values in [-π, π)), a tuple or list."""
    return _make_reader_from(_state_reader(space, slots))


def _make_reader_from(reader: _StateReader) -> Callable:
    """``read(state)``: the n joint values, read as ``reader`` says."""
    serialize, cap, buf, values = reader
    if serialize is None:
        return values

    def read(s):
        serialize(cap, s)
        return values(buf)

    return read


class _CellTable:
    """The free bits of a map that answers cell by cell (a level tree), indexed by flat cell
    index as the dense tables are (``table[lin]`` -> bool): the index is split into the cell's
    n indices by the grid's strides and the cell answered by ``cell_free``."""

    __slots__ = ("_cell_free", "_strides")

    def __init__(self, cell_free: Callable, strides: tuple[int, ...]) -> None:
        self._cell_free = cell_free
        self._strides = strides

    def __getitem__(self, lin: int) -> bool:
        cell = []
        for stride in self._strides:
            i, lin = divmod(lin, stride)
            cell.append(i)
        return self._cell_free(cell)


class _Grid:
    """Plain-number views of a map's grid, shared by the compiled and the Python checkers.

    For a dense map ``flat`` holds its free bits; for a map that answers cell by cell
    (:func:`is_lazy_map`) ``flat`` is None and :meth:`table` asks the map.
    """

    def __init__(self, cmap):
        try:  # held weakly: a grid cached on its map (``_grid_of``) must not keep the map alive
            self._map = weakref.ref(cmap)
        except TypeError:  # not weak-referenceable (a duck-typed map): held, and never cached
            self._map = lambda: cmap
        names, lower, upper, wrap = joint_info(cmap)
        self.names = names
        self.n = len(names)
        self.lazy = is_lazy_map(cmap)
        self.shape = tuple(int(v) for v in (cmap.shape if self.lazy else cmap.free.shape))
        if len(self.shape) != self.n:
            raise PlanningError("map grid is %d-D but has %d joints" % (len(self.shape), self.n))
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            scale = np.asarray(self.shape) / (upper - lower)
        for k in range(self.n):
            if not (
                math.isfinite(lower[k])
                and math.isfinite(upper[k])
                and lower[k] < upper[k]
                and math.isfinite(scale[k])
                and scale[k] > 0
                and self.shape[k] >= 1
            ):
                raise PlanningError(
                    "map joint %r: limits [%r, %r] over %d cells are not a usable grid axis (finite "
                    "limits, lower < upper, a finite cell width)"
                    % (names[k], float(lower[k]), float(upper[k]), self.shape[k])
                )
        self.lower = tuple(float(v) for v in lower)
        self.upper = tuple(float(v) for v in upper)
        self.wrap = tuple(bool(v) for v in wrap)
        self.scale = tuple(float(v) for v in scale)
        self.strides = tuple(int(np.prod(self.shape[k + 1 :], dtype=np.int64)) for k in range(self.n))
        self.shape_arr = np.asarray(self.shape, dtype=np.int64)
        self.strides_arr = np.asarray(self.strides, dtype=np.int64)
        self.flat = None if self.lazy else np.ascontiguousarray(cmap.free, dtype=bool).reshape(-1)

    @property
    def cmap(self):
        """The map (alive while its caller holds it)."""
        return self._map()

    def table(self):
        """The free bits, indexed by flat cell index to a bool: a tuple (fast to index) or, for big
        grids, a bool view of bytes (cached on the map); for a map that answers cell by cell, a
        :class:`_CellTable` asking it (it holds the map: made afresh, not cached on it)."""
        if self.lazy:
            return _CellTable(self.cmap.cell_free, self.strides)
        flat = self.flat
        if flat.size <= _TUPLE_TABLE_MAX:
            return map_cached(self.cmap, "tuple_table", lambda: tuple(flat.tolist()))
        return map_cached(self.cmap, "bytes_table", lambda: memoryview(bytes(flat.view(np.uint8))).cast("?"))

    def cell_of(self, q) -> tuple[int, ...] | None:
        """``CSpaceMap.cell_of`` of one configuration (n floats), in plain Python with the same
        float operations: the cell index, or None outside the limits or not finite."""
        return cell_of_values(q, self.lower, self.upper, self.wrap, self.scale, self.shape)

    def cell_free_scalar(self, q) -> bool:
        """``is_free`` of one configuration, in plain Python: its cell (:meth:`cell_of`), then one
        bit of the dense map or the tree's ``cell_free`` of that cell."""
        cell = self.cell_of(q)
        if cell is None:
            return False
        if self.lazy:
            return bool(self.cmap.cell_free(cell))
        return bool(self.flat[sum(map(operator.mul, cell, self.strides))])

    def cells_free(self, lin: np.ndarray) -> bool:
        """Whether every cell at the flat indices ``lin`` (int64, inside the grid) is free; a map
        that answers cell by cell is asked in the order given, up to the first blocked cell."""
        if self.lazy:
            return all(map(self.table().__getitem__, lin.tolist()))
        return bool(self.flat[lin].all())


def _make_is_valid(space, slots, grid: _Grid):
    """``isValid(state) -> bool`` for this map and state layout.

    With the compiled lookup (``cspace_planner._gridcheck``, built at install when a C
    compiler is there) the compiled lookup's state twin is returned itself: it reads the
    state in C (``state[k]``, or one ``serialize`` call on compound spaces), with no Python
    frame per check; where serialisation is unavailable a Python function reads the joint
    values and makes one call. Without the compiled lookup, :func:`_python_is_valid`. For a map
    that answers cell by cell, its own compiled lookup (a level tree's ``compiled_lookup()``,
    which descends the tree in C) in the same way, or without one :func:`_lazy_is_valid`.
    """
    ext = backend.active("gridcheck")
    if grid.lazy:
        own = getattr(grid.cmap, "compiled_lookup", None) if ext is not None else None
        compiled = own() if own is not None else None
        if compiled is None:
            return _lazy_is_valid(space, slots, grid)
        return _compiled_is_valid(space, slots, compiled)
    if ext is not None and grid.n <= 8:
        cmap = grid.cmap
        compiled = cmap.compiled_lookup() if isinstance(cmap, CSpaceMap) else None
        if compiled is None:  # a duck-typed map: its own, cached by its bits
            compiled = map_cached(
                cmap,
                "compiled_grid",
                lambda: ext.Grid(grid.lower, grid.upper, grid.shape, grid.wrap, bytes(grid.flat.view(np.uint8))),
            )
        return _compiled_is_valid(space, slots, compiled)
    return _python_is_valid(space, slots, grid)


def _compiled_is_valid(space, slots, compiled):
    """``isValid(state)`` of a compiled lookup (``_gridcheck.Grid``): its state twin, which reads
    the state in C, or where serialisation is unavailable a Python function that reads the
    joint values and makes one call."""
    reader = _twin_reader(space, slots)
    if reader is not False:  # the compiled lookup reads the state itself
        return compiled.on_states(reader)
    read = _make_reader(space, slots)
    return lambda s: compiled(*read(s))


def _python_is_valid(space, slots, grid: _Grid):
    """``isValid(state) -> bool`` in Python, for any number of joints.

    Read the values; per joint: take a continuous joint mod 2π with the float operations of
    ``CSpaceMap`` (except SO2 values of a joint whose range is [-π, π): they lie in it
    already), one subtract, multiply, ``floor`` and a dict lookup (joint cell index -> offset
    into the flat table; a missing key means outside the grid, which raises, so there is no
    bounds test); then one table read. Anything unusual (outside the limits, exactly on the
    upper limit, NaN) raises and goes to the exact scalar path.
    """
    read, tab = _make_reader(space, slots), grid.table()
    turned = (grid.wrap[k] and not (slots[k].so2 and grid.lower[k] == -math.pi) for k in range(grid.n))
    offsets = ({i: i * grid.strides[k] for i in range(grid.shape[k])} for k in range(grid.n))
    axes = tuple(zip(grid.lower, grid.scale, offsets, turned))  # per joint: lower, scale, cell -> offset, mod 2π

    def is_valid(s, read=read, axes=axes, tab=tab, scalar=grid.cell_free_scalar, floor=math.floor, two_pi=TWO_PI):
        lin = 0
        try:
            for x, (lo, sc, offset, turn) in zip(read(s), axes):
                if turn:
                    x = (x - lo) % two_pi + lo
                lin += offset[floor((x - lo) * sc)]
            return tab[lin]
        except (KeyError, ValueError, OverflowError):
            return scalar(read(s))

    return is_valid


def _lazy_is_valid(space, slots, grid: _Grid):
    """``isValid(state) -> bool`` of a map that answers cell by cell, in Python: the cell of the
    state's joint values as read (SO2 values in [-π, π), cover values unrolled; continuous joints
    taken mod 2π as ``cmap.is_free`` takes them), answered by ``cmap.cell_free``
    (:meth:`_Grid.cell_free_scalar`). The function holds the map."""
    read, scalar = _make_reader(space, slots), grid.cell_free_scalar

    def is_valid(s, read=read, scalar=scalar):
        return scalar(read(s))

    return is_valid


def _grid_of(cmap) -> _Grid:
    """The :class:`_Grid` of ``cmap``: made once per ``CSpaceMap`` (a map never changes) and per
    map that answers cell by cell (its grid never changes), afresh for other (duck-typed) maps."""
    if isinstance(cmap, CSpaceMap) or is_lazy_map(cmap):
        return map_cached(cmap, "grid", lambda: _Grid(cmap))
    return _Grid(cmap)


def cell_index(cmap: CSpaceMap | LevelTree, q: ArrayLike) -> tuple[int, ...] | None:
    """``cmap.cell_of(q)``, the same float operations in plain Python (cheaper for one
    configuration): the cell index, or None outside the limits or not finite."""
    return _grid_of(cmap).cell_of(np.asarray(q, dtype=float).reshape(-1).tolist())


def path_array(space: ob.StateSpace, path) -> np.ndarray:
    """The joint values (m, n) of the states of an OMPL path, as :func:`state_to_q` reads them."""
    read = _make_reader(space, state_slots(space))
    return np.array([read(path.getState(i)) for i in range(path.getStateCount())], dtype=float)


def _space_and_grid(si, cmap):
    """``(space, slots, grid)`` of a space information and a map, checked to match."""
    space = si.getStateSpace()
    slots = state_slots(space)
    grid = _grid_of(cmap)
    if len(slots) != grid.n:
        raise PlanningError("state space has %d dimensions, the map %d joints" % (len(slots), grid.n))
    return space, slots, grid


class CSpaceValidityChecker(ob.StateValidityChecker):
    """OMPL state validity from a ``CSpaceMap`` or a ``LevelTree``: quantise the state, read one bit.

    A state is valid iff ``cmap.is_free`` of its joint values (continuous joints mod
    2π; outside the limits, NaN or inf: invalid). O(1) on a dense map: no kinematics, no
    geometry. On a level tree (:func:`is_lazy_map`) it is ``tree.is_free`` of the joint
    values, which computes the rows the state's cell reaches the first time they are
    asked for (milliseconds to a tenth of a second per new row) and reads memoised bits
    after that (in C, with no Python frame, when the extension is built). Holds no
    reference to ``si``; on compound spaces it holds the state space's ``serialize`` method
    to read a state in one call. :func:`validity_function` is the same test as a plain
    function.

    Parameters
    ----------
    si : ompl.base.SpaceInformation
        Its state space must be :func:`state_space` of the map (RealVector, compound
        with SO2 parts, or the RealVector cover).
    cmap : CSpaceMap or LevelTree
        The map whose free cells are the valid states.

    Raises
    ------
    PlanningError
        The state space's dimension differs from the map's joint count, or it is not a
        space :func:`state_space` makes; a map axis that is not a usable grid (non-finite
        limits, ``lower >= upper``).

    Examples
    --------
    >>> import numpy as np
    >>> from ompl import base as ob
    >>> from cspace_planner import CSpaceMap
    >>> from cspace_planner.planning.ompl_adapter import CSpaceValidityChecker, q_to_state, state_space
    >>> free = np.ones((4, 4), bool)
    >>> free[0, 0] = False  # the cell a in [-1, -0.5], b in [0, 0.5]
    >>> cmap = CSpaceMap(free, ["a", "b"], [-1.0, 0.0], [1.0, 2.0])
    >>> si = ob.SpaceInformation(state_space(cmap))
    >>> si.setStateValidityChecker(CSpaceValidityChecker(si, cmap))
    >>> si.isValid(q_to_state(si.getStateSpace(), [0.5, 1.0])), si.isValid(q_to_state(si.getStateSpace(), [-0.9, 0.1]))
    (True, False)
    """

    def __init__(self, si: ob.SpaceInformation, cmap: CSpaceMap | LevelTree) -> None:
        super().__init__(si)
        space, slots, grid = _space_and_grid(si, cmap)
        fast = _make_is_valid(space, slots, grid)
        self._is_valid = fast
        self.isValid = fast  # found first by the trampoline: no bound-method call

    def isValid(self, state) -> bool:  # noqa: D102 (documented on the class)
        return self._is_valid(state)


def validity_function(si: ob.SpaceInformation, cmap: CSpaceMap | LevelTree) -> Callable:
    """The test of :class:`CSpaceValidityChecker` as a plain function ``state -> bool``.

    For ``si.setStateValidityChecker(fn)``: OMPL then calls it without the subclass
    trampoline's attribute lookup. Holds no reference to ``si``.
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
    counts = np.array([abs(b - a) for a, b in fl], dtype=np.int64)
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
        group = steps[g0 : g1 + 1]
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
    return grid.cells_free(cells @ grid.strides_arr)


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


def cells_on_segment(
    cmap: CSpaceMap | LevelTree, q0: ArrayLike, q1: ArrayLike, *, short_way: bool = True
) -> list[np.ndarray]:
    """The grid cells the straight motion ``q0 -> q1`` passes through (exact traversal).

    cmap : CSpaceMap or LevelTree (only its grid is read: no rows of a tree are computed)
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
    grid = _grid_of(cmap)
    q0 = finite_joint_values(q0, grid.names, "motion start")
    q1 = finite_joint_values(q1, grid.names, "motion end")
    t0, t1 = _t_segment(grid, q0, q1, short_way)
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        raise PlanningError("the motion %s -> %s is too far outside the joint limits" % (list(q0), list(q1)))
    if float(np.abs(t1 - t0).sum()) > _MAX_WALK:
        raise PlanningError("the motion %s -> %s crosses more than %d cells" % (list(q0), list(q1), _MAX_WALK))
    return [np.unique(cells, axis=0) for cells in _alternatives(grid, t0, t1)]


def segment_is_free(cmap: CSpaceMap | LevelTree, q0: ArrayLike, q1: ArrayLike, *, short_way: bool = True) -> bool:
    """True when every point of the straight motion ``q0 -> q1`` lies in a free closed cell.

    See :func:`cells_on_segment` for the arguments. A motion of more than ``_MAX_WALK``
    (10^7) cell crossings (many turns of a continuous joint in the cover space): False.
    A non-finite joint value: PlanningError naming the joint. On a level tree each cell is
    answered by ``tree.cell_free``, in traversal order up to the first blocked cell.
    """
    grid = _grid_of(cmap)
    q0 = finite_joint_values(q0, grid.names, "motion start")
    q1 = finite_joint_values(q1, grid.names, "motion end")
    t0, t1 = _t_segment(grid, q0, q1, short_way)
    return _free_t(grid, t0, t1)


def path_is_certified(cmap: CSpaceMap | LevelTree, path: ArrayLike, *, short_way: bool = True) -> bool:
    """True when every segment of ``path`` ((m, n) float, joint values) passes :func:`segment_is_free`:
    the motion validator's walk (compiled when built, over a level tree's compiled rows too),
    the numpy traversal for what it leaves.
    A path that is not an (m, n) array: False; a non-finite value: PlanningError naming the row
    and the joint."""
    try:
        path = np.asarray(path, dtype=float)
    except (TypeError, ValueError):
        return False
    grid = _grid_of(cmap)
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
    """The compiled cell walk of the map (``_gridcheck.Walker``, one per dense map and
    interpolation; for a map that answers cell by cell, a new one over its compiled rows,
    ``compiled_rows()``, each time: cached on the map it would keep the map alive), or None
    without the extension, beyond 8 joints or for a map without compiled rows."""
    ext = backend.active("gridcheck")
    if ext is None or grid.n > 8:
        return None
    if grid.lazy:
        own = getattr(grid.cmap, "compiled_rows", None)
        rows = own() if own is not None else None
        if rows is None:
            return None
        return ext.Walker(grid.lower, grid.upper, grid.shape, grid.wrap, rows, short_way, _TIE_TOL, _MAX_WALK)
    return map_cached(
        grid.cmap,
        "compiled_walker_%d" % short_way,
        lambda: ext.Walker(
            grid.lower,
            grid.upper,
            grid.shape,
            grid.wrap,
            bytes(grid.flat.view(np.uint8)),
            short_way,
            _TIE_TOL,
            _MAX_WALK,
        ),
    )


def _make_check_motion(space, slots, grid: _Grid, short_way: bool):
    """``checkMotion(s1, s2) -> bool``: the exact traversal of the motion between two states.

    With the compiled extension (``_gridcheck.Walker``) the walker's state twin is returned
    itself: it reads the states in C, as the lookup's does, and calls the numpy traversal for
    the motions it leaves; where serialisation is unavailable a Python function reads the
    states and calls the walker. On a level tree the walker asks the tree's compiled rows for
    each cell (a missing row computed through the tree). Without it, and for a map that answers
    cell by cell without compiled rows (its table a :class:`_CellTable`), the walk runs in
    Python (:func:`_walk_n`, any number of joints).

    The walk (Amanatides–Woo), per joint: the first and last cell, the direction, and the
    parameter of the next boundary crossing (computed from its index, not accumulated). A
    motion that leaves the limits of a bounded joint is rejected before walking. It steps
    the joint with the smallest next crossing, moves the flat-table index, reads one entry.
    Ties (crossings within ``_TIE_TOL``), a joint at rest exactly on a cell boundary, and
    (in Python) motions of more than ``_FAST_MAX_CROSSINGS`` crossings go to the numpy
    traversal (:func:`_free_t`), which decides them exactly (ties conservatively).
    """

    def slow(a, b):
        t0, t1 = _t_segment(grid, a, b, short_way)
        return _free_t(grid, t0, t1)

    read = _make_reader(space, slots)
    walker = _compiled_walker(grid, short_way)
    if walker is not None:
        reader = _twin_reader(space, slots)
        if reader is not False:  # the walk reads the states itself; the slow path in Python
            return walker.on_states(lambda s1, s2: slow(read(s1), read(s2)), reader)

        def check_compiled(s1, s2):
            a, b = read(s1), read(s2)
            verdict = walker(*a, *b)
            return slow(a, b) if verdict is None else verdict

        return check_compiled
    return _walk_n(grid, short_way, _state_reader(space, slots), slow)


def _walk_n(grid: _Grid, short_way: bool, reader: _StateReader, slow):
    """The Python walk of :func:`_make_check_motion`, for any number of joints.

    ``slow(a, b)`` (joint-value tuples) decides the motions the walk leaves. One pass over the
    joints sets the walk up (first cell, direction, crossings, the flat-table index of the
    first cell) and rejects motions that leave the limits; the joints that cross boundaries are
    then walked by :func:`_step_one` (one such joint: no ties) or :func:`_step_many`.
    """
    axes = tuple(zip(grid.lower, grid.scale, grid.shape, grid.strides, grid.wrap))
    read, tab = _make_reader_from(reader), grid.table()

    def check_motion(
        s1,
        s2,
        read=read,
        axes=axes,
        tab=tab,
        slow=slow,
        short_way=short_way,
        pi=math.pi,
        two_pi=TWO_PI,
        max_cross=_FAST_MAX_CROSSINGS,
        floor=math.floor,
        ceil=math.ceil,
    ):
        a, b = read(s1), read(s2)
        lin = total = 0
        moving = []  # per joint crossing boundaries: (first cell, crossings, step, offset, t0, d, N, stride, wraps)
        try:
            for x, y, (lo, sc, N, S, wr) in zip(a, b, axes):
                if wr:
                    t0 = ((x - lo) % two_pi + lo - lo) * sc
                    dl = y - x
                    if short_way and not -pi <= dl <= pi:
                        dl += -two_pi if dl > 0.0 else two_pi
                    t1 = t0 + dl * sc
                else:
                    t0, t1 = (x - lo) * sc, (y - lo) * sc
                d = t1 - t0
                if d > 0.0:
                    c, st, of = floor(t0), 1, 1
                    r = ceil(t1) - 1 - c
                elif d < 0.0:
                    c, st, of = ceil(t0) - 1, -1, 0
                    r = c - floor(t1)
                elif d == 0.0:
                    c = floor(t0)
                    if c == t0:
                        return slow(a, b)  # at rest on a cell boundary
                    r = st = of = 0
                else:
                    return False  # NaN
                if wr:
                    lin += c % N * S
                elif c < 0 or c >= N or not 0 <= c + st * r < N:
                    return False  # leaves the joint limits
                else:
                    lin += c * S
                if r:
                    total += r
                    moving.append((c, r, st, of, t0, d, N, S, wr))
        except (ValueError, OverflowError):  # NaN or inf
            return False
        if total > max_cross:
            return slow(a, b)
        if not tab[lin]:
            return False
        if not moving:
            return True
        if len(moving) == 1:  # no ties
            c, r, st, _, _, _, N, S, wr = moving[0]
            return _step_one(tab, lin, c, r, st, N, S, wr)
        verdict = _step_many(tab, lin, moving)
        return slow(a, b) if verdict is None else verdict

    return check_motion


def _step_one(tab, lin: int, c: int, r: int, st: int, N: int, S: int, wr: bool) -> bool:
    """The walk of one joint across ``r`` boundaries (the others at rest): is every cell free?

    ``lin`` is the flat index of the first cell, ``c`` its unwrapped index on the joint, ``st``
    the direction, ``S`` the stride. Without wrap the cells are ``lin + k·st·S``, read in one
    pass in C; on a wrapping joint the cell index is taken mod ``N``, one step at a time.
    """
    if not wr:
        step = st * S
        return all(map(tab.__getitem__, range(lin + step, lin + (r + 1) * step, step)))
    w = c % N
    for _ in range(r):
        c += st
        v = c % N
        lin += (v - w) * S
        w = v
        if not tab[lin]:
            return False
    return True


def _step_many(tab, lin: int, moving: list, tie: float = _TIE_TOL, inf: float = math.inf) -> bool | None:
    """The walk of several joints that cross boundaries, from the free cell at flat index ``lin``.

    ``moving`` holds one record per such joint, as :func:`_walk_n` builds them. Steps the joint
    whose next crossing comes first (its parameter ``(c + offset - t0) / d`` computed from the
    cell index, not accumulated) and reads the new cell: False at the first blocked cell, True
    at the end, None where two crossings are tied within ``tie`` (through an edge or corner:
    the numpy traversal decides).
    """
    walk = [[(c + of - t0) / d, c, r, st, of, t0, d, N, S, wr, c % N] for c, r, st, of, t0, d, N, S, wr in moving]
    while True:
        m = min(walk)  # the joint whose next crossing comes first (the first of equals)
        u = m[0]
        if u == inf:
            return True
        for o in walk:
            if o is not m and o[0] - u <= tie:
                return None  # tied crossings
        _, c, r, st, of, t0, d, N, S, wr, w = m
        c += st
        if wr:
            v = c % N
            lin += (v - w) * S
            m[10] = v
        else:
            lin += st * S
        if not tab[lin]:
            return False
        m[1] = c
        m[2] = r = r - 1
        m[0] = (c + of - t0) / d if r else inf


class CSpaceMotionValidator(ob.MotionValidator):
    """OMPL motion validity from a ``CSpaceMap`` or a ``LevelTree``, exact at the map's resolution.

    ``checkMotion(s1, s2)`` is True iff every point of the motion, interpolated as the
    space interpolates (continuous joints the short way round on SO2 axes, linearly in
    the RealVector cover), lies in a free closed cell: an exact voxel traversal, not
    sampling (see :func:`segment_is_free`). Motions of more than 10^7 cell crossings
    are refused (False). The ``lastValid`` overload is not served by the bindings
    (planners get True/False only). Holds no reference to ``si``. On a level tree each
    cell the walk reaches is answered by the tree (in C over ``tree.compiled_rows()`` when the
    extension is built, else by ``tree.cell_free``; rows computed on first use); the walk
    stops at the first blocked cell.

    Parameters
    ----------
    si : ompl.base.SpaceInformation
        Its state space must be :func:`state_space` of the map (SO2 axes: motions go the
        short way round; the RealVector cover: straight in the unrolled values).
    cmap : CSpaceMap or LevelTree
        The map whose free cells the motions must stay in.

    Raises
    ------
    PlanningError
        As :class:`CSpaceValidityChecker`.

    Examples
    --------
    >>> import numpy as np
    >>> from ompl import base as ob
    >>> from cspace_planner import CSpaceMap
    >>> from cspace_planner.planning.ompl_adapter import CSpaceMotionValidator, q_to_state, state_space
    >>> free = np.ones((4, 4), bool)
    >>> free[1:3, 0:3] = False  # a wall across a, open for b in [1.5, 2]
    >>> cmap = CSpaceMap(free, ["a", "b"], [-1.0, 0.0], [1.0, 2.0])
    >>> space = state_space(cmap)
    >>> si = ob.SpaceInformation(space)
    >>> check = CSpaceMotionValidator(si, cmap).checkMotion
    >>> check(q_to_state(space, [-0.9, 0.2]), q_to_state(space, [0.9, 0.2]))  # through the wall
    False
    >>> check(q_to_state(space, [-0.9, 1.8]), q_to_state(space, [0.9, 1.8]))  # through the opening
    True
    """

    def __init__(self, si: ob.SpaceInformation, cmap: CSpaceMap | LevelTree) -> None:
        super().__init__(si)
        space, slots, grid = _space_and_grid(si, cmap)
        short_way = any(slot.so2 for slot in slots)
        fast = _make_check_motion(space, slots, grid, short_way)
        self._check = fast
        self.checkMotion = fast

    def checkMotion(self, s1, s2) -> bool:  # noqa: D102 (documented on the class)
        return self._check(s1, s2)
