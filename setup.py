"""Build hook for the optional compiled cell lookup (pyproject.toml holds the metadata).

The extension speeds up the OMPL validity checker and motion validator; when no C compiler is available the
install still succeeds and the checker uses its pure-Python path (same answers, slower).
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("cspace_planner._gridcheck", ["cspace_planner/_gridcheck.c"],
                             extra_compile_args=["-O2"], optional=True)])
