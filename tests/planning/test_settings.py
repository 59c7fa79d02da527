import pytest

from brrt.errors import BrrtInputError, SettingsError
from brrt.planning.settings import BottleneckSettings, GoalBiasedSettings, RRTStarSettings


def test_defaults_match_the_paper():
    s = RRTStarSettings()
    assert (s.step, s.k_nearest, s.stop_at_first, s.rewire) == (0.05, 3, True, True)
    assert s.goal_radius == s.step
    assert GoalBiasedSettings().p_goal == 0.1
    b = BottleneckSettings()
    assert (b.p_goal, b.p_bottleneck, b.sigma) == (0.2, 0.4, 0.0)


def test_from_dict_round_trip_and_values():
    s = RRTStarSettings.from_dict({"step": 0.02, "k_nearest": 5, "goal_tolerance": 0.01})
    assert s.step == 0.02 and s.k_nearest == 5 and s.goal_radius == 0.01
    assert RRTStarSettings.from_dict(s.to_dict()) == s
    assert RRTStarSettings.from_dict(None) == RRTStarSettings()


@pytest.mark.parametrize("cls", [RRTStarSettings, GoalBiasedSettings, BottleneckSettings])
def test_unknown_key_is_an_error_naming_it(cls):
    with pytest.raises(BrrtInputError, match="stepp"):
        cls.from_dict({"stepp": 0.1})


@pytest.mark.parametrize(
    "bad",
    [
        {"step": 0.0},
        {"step": -0.1},
        {"step": float("inf")},
        {"step": "fast"},
        {"k_nearest": 0},
        {"k_nearest": 2.5},
        {"max_iterations": 0},
        {"time_limit_s": 0},
        {"extra_time_s": -1},
        {"goal_tolerance": 0.0},
        {"stop_at_first": "yes"},
        {"rewire": 1},
    ],
)
def test_invalid_values_raise(bad):
    key = next(iter(bad))
    with pytest.raises(SettingsError, match=key) as info:
        RRTStarSettings.from_dict(bad)
    # the field and the reason apart, so a stage can name its own config key without parsing the message
    assert (info.value.owner, info.value.field) == ("RRTStarSettings", key)
    assert str(info.value) == f"RRTStarSettings.{key}: {info.value.reason}"


def test_sampler_probabilities_validated():
    with pytest.raises(BrrtInputError, match="p_goal"):
        GoalBiasedSettings(p_goal=1.5)
    with pytest.raises(BrrtInputError, match="<= 1"):
        BottleneckSettings(p_goal=0.7, p_bottleneck=0.5)
    with pytest.raises(BrrtInputError, match="sigma"):
        BottleneckSettings(sigma=-0.1)
    with pytest.raises(BrrtInputError, match="project_radius"):
        BottleneckSettings(project_radius=float("nan"))
    assert BottleneckSettings().project_radius == 0.0  # the default: the paper's points as given
    assert BottleneckSettings(project_radius=0.15).project_radius == 0.15


def test_settings_are_frozen():
    s = RRTStarSettings()
    with pytest.raises(AttributeError):
        s.step = 1.0  # type: ignore[misc]


def test_a_settings_error_crosses_a_process_boundary_whole():
    import pickle

    err = SettingsError("ExpertSettings", "p_goal", "must be in [0, 1], got 2.0")
    back = pickle.loads(pickle.dumps(err))  # as a worker process's exception reaches the parent
    assert type(back) is SettingsError and str(back) == str(err) == "ExpertSettings.p_goal: must be in [0, 1], got 2.0"
    assert (back.owner, back.field, back.reason) == (err.owner, err.field, err.reason)
