"""Benchmarks behind ``cspace-plan bench``; imported by nothing but the CLI's bench command.

* :mod:`.suite` — the suite runner and its tables; :mod:`.exact` — the exact checker;
* :mod:`.ompl` — the validity checker and motion validator against OMPL callbacks;
* :mod:`.plan` — planning against OMPL with the exact checker.
"""
