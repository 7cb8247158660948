"""The model: values the rest of the pipeline works on, with no file formats and no libraries
beyond numpy.

* :mod:`.geometry` — shapes, poses, rotations, and the sane ranges of model numbers;
* :mod:`.kinematics` — joint kinds, the DH table, forward kinematics, joint origins and the
  lever/reach bounds every certification argument uses;
* :mod:`.chain` — ``Chain``, ``Body``, ``Geometry``: the robot as the engine sees it;
* :mod:`.scene` — ``Scene``, ``Obstacle``, ``Query``: obstacles in the world frame and named queries.

Nothing here imports :mod:`cspace_planner.io` or anything above it.
"""
