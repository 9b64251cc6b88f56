"""Scenario files, their schema, the loader and its dotted overrides."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

from scenarios.loader import (
    ScenarioError,
    apply_overrides,
    list_scenarios,
    load_scenario,
    parse_override,
    scenario_to_yaml,
    validate_scenario,
)
from scenarios.schema import Scenario

PAPER_SCENARIOS = ("garage_a", "garage_b", "garage_corridor", "garage_outside", "garage_large", "random_garage", "open_room")


@pytest.fixture(autouse=True)
def _radio_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RADIO_SEEKER_CACHE", str(tmp_path / "radio_cache"))


def test_every_paper_scenario_is_registered():
    assert set(PAPER_SCENARIOS) <= set(list_scenarios())


@pytest.mark.parametrize("name", list_scenarios())
def test_scenario_loads_and_validates(name):
    s = load_scenario(name)
    assert isinstance(s, Scenario)
    assert s.name == name
    layout = s.resolved_layout()
    x, y, yaw = s.start_pose()
    fx, fy = layout.footprint.size_x_m, layout.footprint.size_y_m
    assert 0 < x < fx and 0 < y < fy and math.isfinite(yaw)
    assert layout.is_free(x, y, s.robot.clearance_radius_m)
    tx = s.radio.transmitter.position_m
    assert 0 <= tx[0] <= fx and 0 <= tx[1] <= fy
    assert s.seeker.model in ("fg", "gp", "gp_limited")
    # config.yaml of a run folder must load back to the same scenario
    again = validate_scenario(yaml.safe_load(scenario_to_yaml(s)))
    assert again == s


def _obstacles(layout):
    return unary_union([Polygon(sd.footprint_polygon()) for sd in layout.solids() if sd.blocks_motion])


def _los_fraction(layout, tx_xy, step_m=1.0):
    """Fraction of free floor points (coarse grid) with a straight 2-D sight line to the
    transmitter that crosses no obstacle footprint (independent of the radio code)."""
    obst = _obstacles(layout)
    fx, fy = layout.footprint.size_x_m, layout.footprint.size_y_m
    pts = [(x, y) for x in np.arange(1.0, fx - 0.5, step_m) for y in np.arange(1.0, fy - 0.5, step_m)]
    free = [p for p in pts if not obst.contains(Point(p))]
    seen = sum(1 for p in free if not LineString([p, tx_xy]).intersects(obst))
    return seen / len(free)


def test_paper_garage_matches_the_description():
    a = load_scenario("garage_a")
    b = load_scenario("garage_b")
    layout = a.resolved_layout()
    assert b.resolved_layout() == layout, "both locations use the same garage"
    assert a.start_pose() == b.start_pose(), "the robot starts at the same place"
    assert (layout.footprint.size_x_m, layout.footprint.size_y_m) == (60.0, 40.0)
    kinds = [sd.kind for sd in layout.solids()]
    assert kinds.count("pillar") >= 15 and kinds.count("car") >= 40 and kinds.count("ramp") >= 1
    assert kinds.count("wall") >= 8  # cores, storage room, ramp walls
    assert layout.outer_walls.openings, "entrances in the outer walls"
    spacing = layout.pillars[0].spacing_m
    assert 7.0 <= spacing[0] <= 9.0
    # Location A is seen in direct line of sight from much less of the garage than location B.
    los_a = _los_fraction(layout, a.radio.transmitter.position_m[:2])
    los_b = _los_fraction(layout, b.radio.transmitter.position_m[:2])
    assert los_a < 0.5 * los_b, (los_a, los_b)
    # ... and not at all from the start.
    obst = _obstacles(layout)
    assert LineString([a.start_pose()[:2], a.radio.transmitter.position_m[:2]]).intersects(obst)


@pytest.mark.parametrize("name", list_scenarios())
def test_robot_cannot_leave_the_footprint(name):
    """The free space reachable from the start (obstacles grown by half the robot's width)
    never touches the footprint's edge: entrances are closed, so no run ends off the floor."""
    from shapely.geometry import box

    s = load_scenario(name)
    lay = s.resolved_layout()
    fx, fy = lay.footprint.size_x_m, lay.footprint.size_y_m
    grown = unary_union([Polygon(sd.footprint_polygon()).buffer(0.25) for sd in lay.solids() if sd.blocks_motion])
    free = box(0, 0, fx, fy).difference(grown)
    parts = getattr(free, "geoms", [free])
    start = Point(s.start_pose()[:2])
    reach = next(p for p in parts if p.buffer(1e-6).contains(start))
    assert reach.distance(box(0, 0, fx, fy).exterior) > 0.05
    assert reach.area > 20.0  # and the robot is not boxed in


def test_corridor_and_outside_scenarios():
    c = load_scenario("garage_corridor")
    obst = _obstacles(c.resolved_layout())
    assert LineString([c.start_pose()[:2], c.radio.transmitter.position_m[:2]]).intersects(obst)
    o = load_scenario("garage_outside")
    lo = o.resolved_layout()
    facade_y = max(w.start_m[1] for w in lo.walls if w.start_m[1] == w.end_m[1])
    assert o.radio.transmitter.position_m[1] > facade_y + 3.0, "the transmitter is outside the building"
    assert o.start_pose()[1] < facade_y


def test_large_scenario_holds_20k_measurements():
    s = load_scenario("garage_large")
    assert s.mission.time_budget_s * s.env.snr_rate_hz >= 20_000
    lay = s.resolved_layout()
    assert lay.footprint.size_x_m * lay.footprint.size_y_m >= 4 * 60 * 40 * 0.99


def test_random_garage_follows_its_seed():
    a = load_scenario("random_garage", ["layout.random.seed=1"])
    b = load_scenario("random_garage", ["layout.random.seed=1"])
    c = load_scenario("random_garage", ["layout.random.seed=2"])
    assert a.resolved_layout() == b.resolved_layout()
    assert a.resolved_layout() != c.resolved_layout()


# ---- overrides ----------------------------------------------------------------------------


def test_overrides_are_yaml_scalars_applied_before_validation():
    s = load_scenario(
        "garage_a",
        ["radio.shadowing.sigma_db=6", "seeker.model=gp", "mission.stop_at_source=true", "seed=7",
         "radio.transmitter.position_m=[50.5, 33.0, 1.2]", "layout.walls.0.thickness_m=0.3"],
    )
    assert s.radio.shadowing.sigma_db == 6.0
    assert s.seeker.model == "gp"
    assert s.mission.stop_at_source is True
    assert s.seed == 7
    assert s.radio.transmitter.position_m == (50.5, 33.0, 1.2)
    assert s.resolved_layout().walls[0].thickness_m == 0.3


def test_parse_override():
    assert parse_override("a.b=2") == (["a", "b"], 2)
    assert parse_override("a=2.5") == (["a"], 2.5)
    assert parse_override("a=off") == (["a"], False)
    assert parse_override("a=[1, 2]") == (["a"], [1, 2])
    assert parse_override("a=hello") == (["a"], "hello")
    for bad in ("a.b", "=3", "a..b=1"):
        with pytest.raises(ScenarioError, match="override"):
            parse_override(bad)


def test_apply_overrides_leaves_the_input_unchanged():
    raw = {"a": {"b": 1}, "l": [{"x": 1}]}
    out = apply_overrides(raw, ["a.b=2", "l.0.x=5", "new.key=3"])
    assert out == {"a": {"b": 2}, "l": [{"x": 5}], "new": {"key": 3}}
    assert raw == {"a": {"b": 1}, "l": [{"x": 1}]}
    with pytest.raises(ScenarioError, match=r"l\.3"):
        apply_overrides(raw, ["l.3.x=1"])
    with pytest.raises(ScenarioError, match="is a value"):
        apply_overrides(raw, ["a.b.c=1"])


@pytest.mark.parametrize(
    "override, field, value",
    [
        ("seeker.beta=2", "seeker.beta", "2"),  # unknown key
        ("radio.shadowing.sigma_db=-3", "radio.shadowing.sigma_db", "-3"),  # out of range
        ("mission.time_budget_s=abc", "mission.time_budget_s", "'abc'"),  # wrong type
        ("robot.base=wheeled", "robot.base", "'wheeled'"),
        ("layout.walls.1.thickness_m=0", "layout.walls[1].thickness_m", "0"),
        ("seeker.planner=astar", "seeker.planner", "astar"),
        ("seeker.model_params.k_globl=3", "seeker.model_params", "k_globl = 3"),
        ("robot.start.y_m=2.8", "robot.start", "(6.0, 2.8)"),
        ("env.control_rate_hz=30", "env.control_rate_hz", "30.0"),  # 16.7 legged physics steps
    ],
)
def test_bad_override_names_field_and_value(override, field, value):
    with pytest.raises(ScenarioError) as e:
        load_scenario("garage_a", [override])
    msg = str(e.value)
    assert "garage_a.yaml" in msg and field in msg and value in msg and f"--set {override}" in msg


def test_unknown_scenario_lists_available():
    with pytest.raises(ScenarioError) as e:
        load_scenario("no_such_garage")
    for name in ("garage_a", "garage_b", "open_room"):
        assert name in str(e.value)


def test_malformed_yaml_names_file_and_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("name: broken\nmission:\n  time_budget_s: [1, 2\nseed: 3\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    msg = str(e.value)
    assert str(p) in msg and "malformed YAML" in msg
    line = int(msg.split(str(p) + ":")[1].split(":")[0])
    assert line in (3, 4)  # the unclosed flow sequence starts on line 3; the parser notices on line 4


def test_unknown_section_key_is_rejected(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({**_tiny(), "mision": {"time_budget_s": 3}}))
    with pytest.raises(ScenarioError, match=r"mision.*unknown field"):
        load_scenario(p)


def _tiny() -> dict:
    return {
        "name": "tiny",
        "layout": {"footprint": {"size_x_m": 8.0, "size_y_m": 6.0}, "outer_walls": {"thickness_m": 0.2},
                   "pillars": [{"origin_m": [4.0, 3.0], "spacing_m": [1.0, 1.0], "count": [1, 1], "size_m": 0.6}]},
        "radio": {"transmitter": {"position_m": [7.0, 5.0, 1.0]}},
        "robot": {"base": "planar", "start": {"x_m": 1.5, "y_m": 1.5}},
    }


@pytest.mark.parametrize(
    "start, match",
    [
        ((4.0, 3.0), r"robot\.start: \(4\.0, 3\.0\) m is not free.*pillar"),
        ((20.0, 3.0), r"robot\.start: \(20\.0, 3\.0\) m lies outside the footprint"),
        ((0.3, 3.0), r"robot\.start: \(0\.3, 3\.0\) m is not free"),
    ],
)
def test_start_pose_checked_against_layout(start, match):
    raw = _tiny()
    raw["robot"]["start"] = {"x_m": start[0], "y_m": start[1]}
    with pytest.raises(ScenarioError, match=match):
        validate_scenario(raw, "tiny.yaml")


def test_transmitter_outside_footprint_is_rejected():
    raw = _tiny()
    raw["radio"]["transmitter"]["position_m"] = [9.0, 5.0, 1.0]
    with pytest.raises(ScenarioError, match=r"radio\.transmitter\.position_m: \(9\.0, 5\.0\)"):
        validate_scenario(raw, "tiny.yaml")


def test_layout_file_resolves_relative_to_scenario(tmp_path):
    (tmp_path / "sub").mkdir()
    raw = _tiny()
    (tmp_path / "sub" / "room.yaml").write_text(yaml.safe_dump(raw.pop("layout")))
    raw["layout_file"] = "sub/room.yaml"
    (tmp_path / "scn.yaml").write_text(yaml.safe_dump(raw))
    s = load_scenario(tmp_path / "scn.yaml", ["layout.footprint.size_x_m=9"])
    assert s.resolved_layout().footprint.size_x_m == 9.0
    # an invalid layout in the referenced file names both files
    bad = yaml.safe_load((tmp_path / "sub" / "room.yaml").read_text())
    bad["outer_walls"]["thickness_m"] = -1
    (tmp_path / "sub" / "room.yaml").write_text(yaml.safe_dump(bad))
    with pytest.raises(ScenarioError) as e:
        load_scenario(tmp_path / "scn.yaml")
    assert "room.yaml" in str(e.value) and "layout.outer_walls.thickness_m = -1" in str(e.value)
    raw["layout_file"] = "missing.yaml"
    (tmp_path / "scn2.yaml").write_text(yaml.safe_dump(raw))
    with pytest.raises(ScenarioError, match="missing.yaml"):
        load_scenario(tmp_path / "scn2.yaml")


# ---- every scenario builds its environment and steps ------------------------------------


@pytest.mark.parametrize("name", list_scenarios())
def test_scenario_env_steps_one_second(name):
    """Build the scenario's env (real radio sensor only for the tiny room: the others would
    ray-trace a full map) and step 1 s of sim time with a gentle forward command."""
    from scenarios.runner import build, derive_seeds
    from sim.env import EnvConfig, make_env
    from sim.sensors import ConstantSnr

    s = load_scenario(name)
    if name == "open_room":
        env, _agent, _layout, _tx = build(s)
    else:
        env_cfg = EnvConfig.model_validate({**s.env.model_dump(), "time_limit_s": s.mission.time_budget_s})
        env = make_env(s.resolved_layout(), s.robot.robot_config(), env_cfg, s.start_pose(), derive_seeds(s.seed)["env"],
                       snr_sensor=ConstantSnr(12.0), transmitter_m=s.radio.transmitter.position_m)
    spec = env.observation_spec()
    ts = env.reset()
    n = int(round(1.0 / env.control_timestep_s))
    fresh = 0
    for _ in range(n):
        ts = env.step(np.array([0.2, 0.0, 0.0]))
        obs = ts.observation
        assert set(obs) == set(spec)
        for k, v in obs.items():
            a = np.asarray(v)
            assert a.shape == spec[k].shape, (k, a.shape, spec[k].shape)
            if a.dtype.kind == "f" and k != "snr_db":
                assert np.all(np.isfinite(a)), k
        if bool(obs["snr_fresh"]):
            fresh += 1
            assert math.isfinite(float(obs["snr_db"]))
    assert abs(float(ts.observation["time_s"]) - 1.0) < 1e-6
    assert fresh >= 5  # 10 Hz SNR
