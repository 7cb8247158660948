"""Browser replay with meshcat: every place meshcat is touched.

* :mod:`.replay` — ``replay_html`` (a self-contained page), ``save_replay_html``, ``serve``
  (a live view);
* :mod:`.scene` — the robot and the obstacles as meshcat objects;
* :mod:`.cspace` — the C-space view: 2–3-joint maps whole, larger maps and level trees as their
  projection onto the first three joints (bodies 1–3 only);
* :mod:`.shapes` — the project's shapes as meshcat geometry.
"""
