"""Browser replay with meshcat: every place meshcat is touched.

* :mod:`.replay` — ``replay_html`` (a self-contained page), ``save_replay_html``, ``serve``
  (a live view);
* :mod:`.scene` — the robot and the obstacles as meshcat objects;
* :mod:`.cspace` — the C-space view of 2–3-joint maps;
* :mod:`.shapes` — the project's shapes as meshcat geometry.
"""
