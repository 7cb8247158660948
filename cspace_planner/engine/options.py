"""The engine's knobs and the bounds of the settings a user gives (a module of its own: the
command line reads the defaults and bounds without importing the engine or OMPL)."""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, fields

from ..errors import BuildError

MAX_MARGIN = 1e3  # m: a larger clearance is a mistake, not a robot's
MAX_TIME_LIMIT = 1e6  # s: OMPL's timed termination wraps around past ~9.2e9 s (int64 nanoseconds)

# options that only schedule the work: the map is the same whatever their values (tested)
SCHEDULING = ("threads", "pair_budget", "flush_rows")


@dataclass(frozen=True)
class EngineOptions:
    """Knobs of the engine (defaults are what the benchmarks and tests use).

    Only ``threads``, ``pair_budget`` and ``flush_rows`` (``SCHEDULING``) schedule the work;
    every other field decides the map (:meth:`map_settings`).

    Parameters
    ----------
    oversample : int
        Bins per cell along the joint's own coordinate (phi or z).
    bin_scale : float
        Radial/axial bin size as a fraction of the level's inherent slack.
    cover_scale : float
        Obstacle sample cover radius as a fraction of that slack.
    sub : int
        Sub-cells per bin and axis for the link occupancy test.
    min_size : float
        Smallest bin / cover size, m.
    pairs_per_cell, pairs_min, pairs_max : float
        The work budget of a level in obstacle-point × row pairs (per cell of the whole
        grid, clipped): bins and cover shrink down to ``finest`` of the defaults while the
        budget allows, and grow up to ``coarsest``. A budget r times the default (r > 1, see
        :meth:`budget_ratio`) multiplies pairs_max by r and divides finest by sqrt(r), so
        that it buys a tighter map.
    finest, coarsest : float
        The range of the bins' and cover's scale relative to their defaults.
    grid_max : float
        Distance evaluations allowed for one link occupancy (not lifted by the budget: on
        mesh links they are costly).
    pair_budget : int
        Obstacle-point × row pairs per batch (a memory bound).
    flush_rows : int
        Rows per FFT batch (small batches keep the FFT work in cache).
    merge_tolerance : float
        A link-profile row may use a superset row with this fraction more bins.
    dilation_levels : int
        Classes of obstacle points by the prefix motion they need covered (more classes:
        each point's dilation closer to its own bound, a few more FFT groups).
    threads : int
        Worker threads for the rows of a level (numpy releases the GIL; 1 by default).

    Raises
    ------
    BuildError
        Naming the field: an integer knob that is not an integer (bool included) within
        ``_INT_RANGES``; another knob that is not a finite number above its lower bound
        (> 0; merge_tolerance >= 0); finest > coarsest; pairs_min > pairs_max. Integers
        are stored as int, other numbers that are not a plain int or float as float.

    Examples
    --------
    >>> from cspace_planner import EngineOptions
    >>> options = EngineOptions(pairs_per_cell=24)
    >>> options.budget_ratio(), options.oversample
    (4.0, 2)
    >>> "threads" in options.map_settings(), "pairs_per_cell" in options.map_settings()
    (False, True)
    >>> EngineOptions(sub=0)
    Traceback (most recent call last):
    ...
    cspace_planner.errors.BuildError: EngineOptions.sub must be an integer in [1, 64], got 0
    """

    oversample: int = 2
    bin_scale: float = 0.5
    cover_scale: float = 0.35
    sub: int = 2
    min_size: float = 2e-3
    pairs_per_cell: float = 6.0
    pairs_min: float = 4e6
    pairs_max: float = 1.5e8
    finest: float = 0.6
    coarsest: float = 2.0
    grid_max: float = 1.5e6
    pair_budget: int = 3_000_000
    flush_rows: int = 64
    merge_tolerance: float = 0.1
    dilation_levels: int = 8
    threads: int = 1

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _INT_RANGES:
                lo, hi = _INT_RANGES[f.name]
                if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not lo <= value <= hi:
                    raise BuildError(
                        "EngineOptions.%s must be an integer in [%d, %d], got %r" % (f.name, lo, hi, value)
                    )
                object.__setattr__(self, f.name, int(value))
                continue
            try:
                x = math.nan if isinstance(value, bool) or not isinstance(value, numbers.Real) else float(value)
            except OverflowError:
                x = math.inf
            ok = math.isfinite(x) and (x >= 0.0 if f.name == "merge_tolerance" else x > 0.0)
            if not ok and f.name == "pairs_per_cell":
                raise BuildError(
                    "the bin budget (EngineOptions.pairs_per_cell; --bin-budget on the command line) "
                    "must be a positive number of pairs per map cell, got %r" % (value,)
                )
            if not ok:
                raise BuildError(
                    "EngineOptions.%s must be a finite number %s 0, got %r"
                    % (f.name, ">=" if f.name == "merge_tolerance" else ">", value)
                )
            if type(value) not in (int, float):  # numpy scalars and other Reals: a plain float
                object.__setattr__(self, f.name, x)
        if self.finest > self.coarsest:
            raise BuildError(
                "EngineOptions.finest (%r) must not exceed EngineOptions.coarsest (%r)" % (self.finest, self.coarsest)
            )
        if self.pairs_min > self.pairs_max:
            raise BuildError(
                "EngineOptions.pairs_min (%r) must not exceed EngineOptions.pairs_max (%r)"
                % (self.pairs_min, self.pairs_max)
            )

    def budget_ratio(self) -> float:
        """How many times the default bin budget this one is, at least 1."""
        return max(1.0, self.pairs_per_cell / _DEFAULT_PAIRS)

    def map_settings(self) -> dict:
        """The options that decide the map (all but those that only schedule the work): what a
        cache key must hold."""
        return {k: v for k, v in asdict(self).items() if k not in SCHEDULING}


_INT_RANGES = {
    "oversample": (1, 64),
    "sub": (1, 64),
    "pair_budget": (1, 10**12),
    "flush_rows": (1, 10**9),
    "dilation_levels": (1, 64),
    "threads": (1, 4096),
}
_DEFAULT_PAIRS = EngineOptions.__dataclass_fields__["pairs_per_cell"].default
