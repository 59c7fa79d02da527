import sqlite3

import numpy as np
import pytest

import ompl  # noqa: F401  (a required dependency: its absence fails, not skips)

from brrt.evaluation.ompl_baseline import OmplSettings, ompl_solve, set_seed_once, write_benchmark_log
from brrt.planning import PlanningProblem, SceneChecker, dense_path_check

from planning_scenes import DOMAIN, TOOL_R, box_with_slot


@pytest.mark.parametrize("planner,motion", [("RRTstar", "discrete"), ("RRTstar", "exact"), ("RRTConnect", "discrete")])
def test_ompl_solves_with_our_checker(planner, motion):
    set_seed_once(1)
    scene = box_with_slot()
    checker = SceneChecker(scene, TOOL_R)
    problem = PlanningProblem([-0.4, 0.0, 0.3], [0.4, 0.0, -0.3], DOMAIN)
    r = ompl_solve(problem, checker, OmplSettings(planner=planner, motion=motion, time_limit_s=5.0))
    assert r.solved and r.tree_size > 2 and r.collision_checks > 0
    assert np.allclose(r.waypoints[0], problem.start) and np.allclose(r.waypoints[-1], problem.goal)
    dense = dense_path_check(r.waypoints, scene, TOOL_R)
    if motion == "exact":
        assert r.motion_calls > 0 and dense.free
    else:
        # Discrete checks place free spheres at most one tool radius r apart along each edge. Every obstacle lies
        # outside both of two such spheres, so it comes no nearer than sqrt(r^2 - (r/2)^2) to a point between
        # them: the tool may graze an obstacle by (1 - sqrt(3)/2) r between checks, and by no more.
        assert r.motion_calls == 0 and dense.min_clearance >= -(1 - np.sqrt(3) / 2) * TOOL_R
    with pytest.raises(RuntimeError, match="fresh process"):
        set_seed_once(2)


def test_benchmark_log_parses_with_ompls_reader(tmp_path):
    from ompl.tools import readBenchmarkLog

    runs = [{"time_s": 0.1 * i, "solved": i % 2 == 0, "tree_size": 10 * i, "path_length": None if i % 2 else 1.5,
             "collision_checks": 100, "seed": i} for i in range(3)]
    log = tmp_path / "b.log"
    write_benchmark_log(log, experiment="exp", planners={"scene/ours": runs, "scene/ompl": runs[:2]},
                        time_limit_s=10.0, total_time_s=1.0, setup="test", settings={"range": 0.05})
    db = tmp_path / "b.db"
    readBenchmarkLog(str(db), [str(log)], moveitformat=False)
    con = sqlite3.connect(db)
    names = [n for (n,) in con.execute("SELECT name FROM plannerConfigs ORDER BY id")]
    assert names == ["scene/ours", "scene/ompl"]
    rows = con.execute("SELECT time, solved, graph_states, solution_length FROM runs WHERE plannerid = 1").fetchall()
    assert rows == [(0.0, 1, 0, 1.5), (0.1, 0, 10, None), (0.2, 1, 20, 1.5)]
