"""benchmarks/unknown_world.py: its ``pipeline`` variant is the set-up the data was sensed with, for any robot."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.settings import CameraView, SensorSettings


@pytest.fixture(scope="module")
def uw(benchmark_module):
    return benchmark_module("unknown_world")


def test_the_pipeline_variant_is_read_from_the_manifest(uw):
    views = (CameraView(azimuth_deg=45.0), CameraView(position=(0.0, 0.0, 3.0), look_at=(0.5, 0.0, 0.4), tilt_deg=80.0))
    q = [0.1, -1.2, 0.3, -1.0, 0.0, 0.2]  # not the UR5's folded pose: another robot's home, say
    man = json.loads(json.dumps({"sensor": asdict(SensorSettings(extra_views=views)), "q_home": q,
                                 "octree": {"resolution": 0.03, "unknown": "free"}}))  # fmt: skip
    var = uw.pipeline_variant(man)
    assert var["views"] == views and var["unknown"] == "free"
    np.testing.assert_array_equal(var["q"], q)
    man["octree"]["unknown"] = "occupied"
    assert uw.pipeline_variant(man)["unknown"] == "occupied"
    with pytest.raises(BrrtInputError, match="no 'q_home'"):
        uw.pipeline_variant({k: v for k, v in man.items() if k != "q_home"})
    with pytest.raises(BrrtInputError, match="no 'octree'"):
        uw.pipeline_variant({k: v for k, v in man.items() if k != "octree"})
    with pytest.raises(BrrtInputError, match="malformed sensor, q_home or octree entry"):
        uw.pipeline_variant({**man, "octree": "occupied"})
    with pytest.raises(BrrtInputError, match="octree.unknown is 'maybe', not free or occupied"):
        uw.pipeline_variant({**man, "octree": {"unknown": "maybe"}})
