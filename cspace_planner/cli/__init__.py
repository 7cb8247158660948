"""The ``cspace-plan`` command line (``python -m cspace_planner.cli``).

* :mod:`.main` — the parser and ``main``: every error becomes one ``error:`` line and exit code 2;
* :mod:`.common` — exit codes, the command line's errors, the shared robot options;
* :mod:`.commands` — one ``cmd_*`` per subcommand.
"""
