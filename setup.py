"""Build hook for the optional compiled helpers (pyproject.toml holds the metadata).

``_gridcheck`` speeds up the OMPL validity checker and motion validator and a level tree's
``is_free``, ``_rowbins`` the binning step of the map build (both with the float operations of the
Python paths: no contraction into fused multiply-adds). When no C compiler is available the
install still succeeds and both fall back to their pure-Python/numpy paths (same method, slower).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "cspace_planner._gridcheck",
            ["cspace_planner/_gridcheck.c"],
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        ),
        Extension(
            "cspace_planner._rowbins",
            ["cspace_planner/_rowbins.c"],
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        ),
    ]
)
