"""The exact reference: collision checks on the real geometry with python-fcl.

* :mod:`.selfcollision` — which robot body pairs are checked (adjacency, SRDF
  ``disable_collisions``, allowed pairs);
* :mod:`.exact` — ``ExactChecker``: one configuration against the scene and the robot itself,
  with FCL on the meshes. Tests and benchmarks compare the engine's maps against it.
"""
