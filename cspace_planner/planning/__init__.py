"""Planning on a map with OMPL: every place OMPL is touched.

* :mod:`.ompl_adapter` — ``state_space``, ``CSpaceValidityChecker``, ``CSpaceMotionValidator``,
  ``q_to_state`` / ``state_to_q``, the certified segment traversal;
* :mod:`.planner` — ``plan`` and ``PlanResult``: planner registry, start/goal checks, solve,
  simplification and certification of the path;
* :mod:`.components` — connected components of the free cells (the millisecond infeasibility
  test) and the covering-space lifts of wrapping joints;
* :mod:`.attach` — joining a start or goal outside the free cells to the map by an exactly
  checked segment.
"""
