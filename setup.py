"""The compiled part of brrt (everything else is in pyproject.toml): the RRT* loop, brrt.planning._rrtcore.

Built by ``pip install -e .`` (``make install``) with the system C compiler and Python's headers. Floating-point
contraction is off so that the same seed gives the same tree on machines with and without FMA.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "brrt.planning._rrtcore",
            sources=["src/brrt/planning/_rrtcore.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
        )
    ]
)
