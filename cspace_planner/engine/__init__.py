"""The deconstruction engine: the certified C-space bitmap, level by level (docs/design.md).

* :mod:`.build` — ``build_cspace``: the levels in order, pruning, the map; ``build_tree`` and
  the planning of a level tree's deeper levels;
* :mod:`.levels` — the plan of one level (frames, grids, padding, the certification bounds);
* :mod:`.rows` — the rows of one level: correlation of the link's C-obstacle with the
  workspace occupancy by FFT, per parent cell;
* :mod:`.rasterise` — shapes and swept links onto voxel grids;
* :mod:`.options` — ``EngineOptions`` and the engine's bounds; :mod:`.auto` — the automatic
  resolution; :mod:`.cache` — maps cached on disk by content;
* :mod:`.cmap` — ``CSpaceMap``: the bitmap, its lookups and its file;
* :mod:`.tree` — ``LevelTree``: the map of a chain with more joints than a dense grid holds,
  its rows computed on first use and memoised.
"""
