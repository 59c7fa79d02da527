from __future__ import annotations

import json
import math

import numpy as np
import pytest

from brrt.errors import BrrtInputError, ConfigError
from brrt.geometry.scene import Capsule, Cylinder, Mesh, Obstacle, Pose, Scene, Sphere
from brrt.planning.collision import SceneChecker
from brrt.scenes.families import (
    FAMILIES,
    FamilyParams,
    generate_scene,
    plate_with_holes_mesh,
    tube_mesh,
)

SEEDS = range(8)


def _scene(family: str, seed: int, params: FamilyParams) -> Scene:
    return generate_scene(family, np.random.default_rng(seed), params)


@pytest.fixture(scope="module")
def scenes(params) -> dict[str, list[Scene]]:
    return {f: [_scene(f, s, params) for s in SEEDS] for f in FAMILIES}


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_scene_different_seed_different(family, params):
    a, b = _scene(family, 3, params), _scene(family, 3, params)
    assert a == b
    assert json.dumps(a.metadata, sort_keys=True) == json.dumps(b.metadata, sort_keys=True)
    others = [_scene(family, s, params) for s in (4, 5)]
    assert all(o != a for o in others)


@pytest.mark.parametrize("family", FAMILIES)
def test_metadata_is_complete_and_plain_json(family, scenes, params):
    for sc in scenes[family]:
        m = sc.metadata
        assert m["family"] == family
        assert isinstance(m["variant"], str) and m["variant"]
        json.dumps(m)  # plain types only: it goes into scene.json
        lo, hi = np.asarray(m["workspace"])
        np.testing.assert_allclose(lo, params.workspace[0])
        np.testing.assert_allclose(hi, params.workspace[1])
        for key in ("start_region", "goal_region"):
            if family == "random_clutter":
                assert m[key] is None
            else:
                rlo, rhi = np.asarray(m[key])
                assert np.all(rhi > rlo), (key, m[key])
        if family == "random_clutter":
            assert m["passages"] == []
        else:
            assert len(m["passages"]) >= 1
            assert all(len(p) == 3 for p in m["passages"])


def _keepout_points(params: FamilyParams, n: int = 3000) -> np.ndarray:
    """Random points filling the keep-out cylinder, plus a dense grid just inside its surface."""
    rng = np.random.default_rng(0)
    rad = params.keepout_radius * np.sqrt(rng.random(n))
    th = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0.002, params.keepout_height, n)
    T, Z = np.meshgrid(np.linspace(0, 2 * np.pi, 90, endpoint=False), np.linspace(0.002, params.keepout_height, 30))
    rs = 0.999 * params.keepout_radius
    return np.vstack([np.column_stack([rad * np.cos(th), rad * np.sin(th), z]),
                      np.column_stack([rs * np.cos(T.ravel()), rs * np.sin(T.ravel()), Z.ravel()])])


@pytest.mark.parametrize("family", FAMILIES)
def test_nothing_inside_the_base_keepout_cylinder(family, scenes, params):
    P = _keepout_points(params)
    for sc in scenes[family]:
        free = SceneChecker(sc, 1e-4).points_free(P)
        assert free.all(), f"{sc.name}: {np.count_nonzero(~free)} keep-out points inside obstacles, e.g. {P[~free][0]}"


def test_keepout_check_detects_an_intruder(params):
    """The keep-out test above can fail: an obstacle at the base is caught."""
    sc = _scene("short_cluttered", 0, params)
    bad = Scene(sc.obstacles + (Obstacle("intruder", Sphere(0.05), Pose((0.05, 0.0, 0.3))),))
    P = np.array([[0.05, 0.0, 0.3], [0.0, 0.0, 0.5]])
    assert SceneChecker(bad, 1e-4).points_free(P).tolist() == [False, True]


@pytest.mark.parametrize("family", [f for f in FAMILIES if f != "random_clutter"])
def test_passages_are_free_and_narrow(family, scenes, params):
    r = params.tool_radius
    for sc in scenes[family]:
        P = np.asarray(sc.metadata["passages"], dtype=float)
        ch = SceneChecker(sc, r)
        assert ch.points_free(P).all(), sc.name
        assert np.all(ch.clearances(P) > 0.0), (sc.name, ch.clearances(P))  # clearance beyond the tool radius
        # ...and narrow: a sphere wider than the widest gap the generator makes does not fit there
        fat = SceneChecker(sc, r + 0.5 * params.gap_margin[1] + 0.01)
        assert not fat.points_free(P).any(), (sc.name, fat.clearances(P))


@pytest.mark.parametrize("family", FAMILIES)
def test_obstacle_counts_are_reasonable(family, scenes):
    bounds = {"elongated_human": (3, 5), "narrow_circular": (2, 3), "short_cluttered": (5, 25),
              "random_clutter": (5, 16)}
    lo, hi = bounds[family]
    for sc in scenes[family]:
        assert lo <= len(sc) <= hi, (sc.name, len(sc))


def test_elongated_people_are_person_sized(scenes, params):
    variants = set()
    for sc in scenes["elongated_human"]:
        variants.add(sc.metadata["variant"])
        people = [o for o in sc.obstacles if o.name.startswith("person_")]
        assert 2 <= len(people) <= 4
        for o in people:
            assert isinstance(o.shape, (Capsule, Cylinder))
            cap = o.shape.radius if isinstance(o.shape, Capsule) else 0.0
            top = o.pose.position[2] + 0.5 * o.shape.height + cap
            assert params.human_radius[0] <= o.shape.radius <= params.human_radius[1]
            assert params.human_height[0] - 1e-9 <= top <= params.human_height[1] + 1e-9
            # standing on the floor: the straight part starts at z = 0 (a capsule's lower cap is sunk into it)
            assert o.pose.position[2] - 0.5 * o.shape.height == pytest.approx(0.0, abs=1e-12)
            np.testing.assert_allclose(o.pose.rotation[:, 2], [0, 0, 1], atol=1e-12)  # vertical
    assert variants == {"row", "arc"}


def test_short_cluttered_items_are_low_and_on_the_table(scenes, params):
    shelves = set()
    for sc in scenes["short_cluttered"]:
        shelves.add(sc.metadata["variant"])
        items = [o for o in sc.obstacles if o.name.startswith("item_")]
        assert len(items) >= 5
        for o in items:
            h = o.shape.size[2] if hasattr(o.shape, "size") else o.shape.height
            assert params.item_height[0] - 1e-9 <= h <= params.item_height[1] + 1e-9
            assert o.pose.position[2] == pytest.approx(0.5 * h)
        assert any(o.name == "table" for o in sc.obstacles)
        assert any(o.name == "shelf_board" for o in sc.obstacles) == (sc.metadata["variant"] == "shelf")
    assert shelves == {"shelf"}  # shelf_probability 1 by default: without a shelf the tool goes over the items
    open_p = FamilyParams(reach=params.reach, shoulder_height=params.shoulder_height, shelf_probability=0.0)
    assert _scene("short_cluttered", 0, open_p).metadata["variant"] == "open"


def test_short_cluttered_row_items_block_the_way_over_them(scenes, params):
    """Under the shelf every row item's top is within a tool diameter of the board: no way over an item."""
    r = params.tool_radius
    for sc in scenes["short_cluttered"]:
        board = next(o for o in sc.obstacles if o.name == "shelf_board")
        underside = board.pose.position[2] - 0.5 * board.shape.size[2]
        y_row = board.pose.position[1]
        row = [o for o in sc.obstacles if o.name.startswith("item_") and abs(o.pose.position[1] - y_row) < 1e-12]
        assert len(row) >= 2
        for o in row:
            h = o.shape.size[2] if hasattr(o.shape, "size") else o.shape.height
            assert h < underside and underside - h < 2 * r, (sc.name, o.name, h, underside)
        panel = next(o for o in sc.obstacles if o.name == "shelf_panel")  # closes the way over the board
        assert panel.pose.position[2] + 0.5 * panel.shape.size[2] > params.workspace[1][2]


@pytest.mark.parametrize("family", [f for f in FAMILIES if f != "random_clutter"])
def test_passage_metadata_widths_and_plugs(family, scenes, params):
    for sc in scenes[family]:
        m = sc.metadata
        assert len(m["passage_widths"]) == len(m["passages"])
        assert all(2 * params.tool_radius < w <= 2 * params.tool_radius + params.gap_margin[1] + 1e-9
                   for w in m["passage_widths"]), m["passage_widths"]
        assert len(m["passage_plugs"]) >= len(m["passages"])
        ch = SceneChecker(sc, params.tool_radius)
        for pl in m["passage_plugs"]:
            assert pl["radius"] > params.tool_radius
            if "path" not in pl:  # only openings out of the workspace may go without one
                assert pl["a"][0] > params.workspace[1][0], pl
                continue
            path = np.asarray(pl["path"])
            # the path through the opening is free for the tool (checked every 5 mm)
            dense = np.concatenate([a + (b - a) * np.linspace(0, 1, 1 + int(np.linalg.norm(b - a) / 0.005))[:, None]
                                    for a, b in zip(path[:-1], path[1:])])
            assert ch.points_free(dense).all(), (sc.name, pl)


def test_narrow_circular_walls_are_meshes_and_cover_the_reach(scenes, params):
    variants = set()
    for sc in scenes["narrow_circular"]:
        variants.add(sc.metadata["variant"])
        walls = [o for o in sc.obstacles if o.name.startswith("wall_")]
        assert walls and all(isinstance(o.shape, Mesh) for o in walls)
        for w in walls:  # wide and tall enough that going round a wall is out of reach
            V = w.shape.vertices
            assert V[:, 1].max() - V[:, 1].min() >= 2 * params.reach
            assert V[:, 2].max() - V[:, 2].min() >= params.reach
    variants |= {_scene("narrow_circular", s, params).metadata["variant"] for s in range(8, 30)}
    assert variants == {"plate", "double", "tube"}


def test_random_clutter_varies_shape_types(scenes):
    kinds = {o.shape.type for sc in scenes["random_clutter"] for o in sc.obstacles if o.name.startswith("clutter")}
    assert kinds == {"box", "cylinder", "sphere", "capsule"}


def _edge_balance(F: np.ndarray) -> bool:
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    fwd = {tuple(x) for x in e.tolist()}
    return len(fwd) == len(e) and all((b, a) in fwd for a, b in fwd)


def _volume(V: np.ndarray, F: np.ndarray) -> float:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_plate_mesh_is_closed_outward_and_has_its_holes():
    n = 32
    holes = [(0.2, 0.1, 0.08), (-0.3, -0.2, 0.06)]
    m = plate_with_holes_mesh(1.2, 0.9, 0.02, holes, n)
    assert _edge_balance(m.faces)  # closed, consistently oriented 2-manifold
    polygon = sum(0.5 * n * r * r * math.sin(2 * math.pi / n) for *_, r in holes)
    assert _volume(m.vertices, m.faces) == pytest.approx(0.02 * (1.2 * 0.9 - polygon), rel=1e-9)
    sc = Scene((Obstacle("p", m),))
    ch = SceneChecker(sc, 0.05)
    assert ch.points_free([[0.0, 0.2, 0.1], [0.0, -0.3, -0.2]]).all()  # through the hole centres
    assert not ch.points_free([[0.0, 0.0, 0.0], [0.0, 0.2, 0.1 + 0.08]]).any()  # plate / hole rim


def test_plate_mesh_rejects_a_hole_off_the_plate():
    with pytest.raises(BrrtInputError, match="plate edge"):
        plate_with_holes_mesh(1.0, 1.0, 0.02, [(0.45, 0.0, 0.1)])


def test_tube_mesh_is_closed_with_the_annulus_volume():
    n = 40
    m = tube_mesh(0.06, 0.07, 0.2, n)
    assert _edge_balance(m.faces)
    ring = 0.5 * n * math.sin(2 * math.pi / n) * (0.07**2 - 0.06**2)
    assert _volume(m.vertices, m.faces) == pytest.approx(0.2 * ring, rel=1e-9)


def test_params_scale_with_reach_and_validate():
    ur5, abb = FamilyParams(reach=0.85), FamilyParams(reach=1.44, shoulder_height=0.475, tool_radius=0.06)
    np.testing.assert_allclose(ur5.workspace[0], [0.255, -0.51, 0.0])
    np.testing.assert_allclose(ur5.workspace[1], [0.85, 0.51, 0.089 + 0.68])
    assert abb.workspace[1][0] == pytest.approx(1.44) and abb.keepout_radius == pytest.approx(0.18 * 1.44)
    with pytest.raises(ConfigError, match="unknown keys"):
        FamilyParams.from_dict({"reach": 1.0, "reech": 2})
    with pytest.raises(ConfigError, match="gap_margin"):
        FamilyParams(gap_margin=(0.05, 0.01))
    assert FamilyParams.from_dict({"human_count": [3, 3]}).human_count == (3, 3)


@pytest.mark.parametrize("family", FAMILIES)
def test_abb_sized_scenes_keep_their_invariants(family):
    p = FamilyParams(reach=1.40, shoulder_height=0.475, tool_radius=0.06)
    for seed in range(3):
        sc = _scene(family, seed, p)
        ch = SceneChecker(sc, p.tool_radius)
        P = np.asarray(sc.metadata["passages"], dtype=float).reshape(-1, 3)
        assert ch.points_free(P).all()
        assert SceneChecker(sc, 1e-4).points_free(_keepout_points(p, 1000)).all()


def test_for_robot_reads_the_robot():
    class Fake:
        def reach_radius(self):
            return 1.2

        def shoulder_position(self):
            return np.array([0.1, 0.0, 0.4])

    p = FamilyParams.for_robot(Fake(), tool_radius=0.07, human_count=(3, 4))
    assert (p.reach, p.shoulder_height, p.tool_radius, p.human_count) == (1.2, 0.4, 0.07, (3, 4))
    # no tool radius: the robot's default, scaled from its reach (this one is no catalog robot), not the UR5's 0.05
    assert FamilyParams.for_robot(Fake()).tool_radius == round(0.05 * 1.2 / 0.85, 3) == 0.071


def test_for_robot_takes_a_catalog_robots_own_tool_radius(ur5):
    from brrt.robots.catalog import load_robot

    assert FamilyParams.for_robot(ur5).tool_radius == 0.05
    assert FamilyParams.for_robot(load_robot("abb_irb1410")).tool_radius == 0.06  # was the UR5's 0.05 for any robot


def test_unknown_family_and_bad_rng():
    with pytest.raises(BrrtInputError, match="unknown"):
        generate_scene("forest", np.random.default_rng(0))
    with pytest.raises(BrrtInputError, match="Generator"):
        generate_scene("short_cluttered", 0)  # type: ignore[arg-type]


def test_scene_file_round_trip_keeps_obstacles_and_metadata(tmp_path, params):
    from brrt.geometry.scene_io import load_scene, save_scene

    for family in FAMILIES:
        sc = _scene(family, 1, params)
        save_scene(sc, tmp_path / f"{family}.json")
        back = load_scene(tmp_path / f"{family}.json")
        assert back == sc
        assert back.metadata["passages"] == sc.metadata["passages"]
        assert back.metadata["start_region"] == sc.metadata["start_region"]
