"""brrt: bottleneck-guided RRT* for manipulators in clutter.

The library knows nothing of DVC or Hydra; ``pipeline/`` adapts it to the staged pipeline.
"""

__version__ = "0.1.0"
