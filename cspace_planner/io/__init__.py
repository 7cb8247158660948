"""Every file format the product reads or writes, and nothing else.

* :mod:`.urdf` and :mod:`.robot` — a URDF through yourdfpy into a :class:`~cspace_planner.model.chain.Chain`;
* :mod:`.scene_parse` — the validation helpers every scene format shares (a number, a vector, a
  pose, a mesh reference, each checked where the file gives it, with file and line);
* :mod:`.scene_yaml` (the project's YAML), :mod:`.scene_moveit` (MoveIt ``.scene`` text and
  PlanningScene YAML), :mod:`.scene_files` (``load_scene``: the format of a file chosen by its content);
* :mod:`.meshes` — the one mesh loader (STL, OBJ, DAE, … through trimesh), bounded and checked;
* :mod:`.mapfile` — the C-space map file format; :mod:`.pathfile` — the path JSON of ``plan -o``;
* :mod:`.atomic` — the one atomic-write helper (temporary + rename, devices written through);
* :mod:`.bundled` — where the bundled robots and scenes are installed.

Modules here depend only on :mod:`cspace_planner.model` and :mod:`cspace_planner.errors`.
"""
