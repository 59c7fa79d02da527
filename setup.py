"""The compiled parts of brrt (everything else is in pyproject.toml): the RRT* loop (brrt.planning._rrtcore), the
problem-frame resampling of the bottleneck network (brrt.learning._warpcore) and the voxel geodesics of
brrt.learning.geodesic (brrt.learning._geodesiccore).

Built by ``pip install -e .`` (``make install``) with the system C compiler and Python's headers. Floating-point
contraction is off so that the same seed gives the same tree on machines with and without FMA (and, for the
resampling, so that its output is bit for bit torch's grid_sample).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "brrt.planning._rrtcore",
            sources=["src/brrt/planning/_rrtcore.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
        ),
        Extension(
            "brrt.learning._geodesiccore",
            sources=["src/brrt/learning/_geodesiccore.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
        ),
        Extension(
            "brrt.learning._warpcore",
            sources=["src/brrt/learning/_warpcore.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
        ),
    ]
)
