"""Scenario loading: every bad field is named, unknown keys are refused, TOML round-trips."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm import config
from swarm.config import ConfigError, Scenario
from tests.paths import SCENARIOS


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_scenarios_load_and_round_trip(path: Path) -> None:
    scenario = config.load(path)
    assert scenario.world.name == path.stem
    assert config.from_dict(__import__("tomllib").loads(config.to_toml(scenario))) == scenario


def test_defaults_are_the_papers() -> None:
    s = Scenario()
    assert (s.run.agents, s.netem.r_c, s.world.sense_range) == (3, 6.0, 4.0)
    assert (s.agent.voxel, s.agent.ges_size, s.agent.alloc_period) == (0.1, 2.0, 1.0)
    assert (s.agent.method, s.agent.metric, s.netem.comm, s.agent.ext) == (
        "voronoi", "geodesic", "loc", "ext")
    assert s.agent.rho_ff > 1


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_scenarios_choose_the_agent_values_of_config_py(path: Path) -> None:
    """So a bench or test built from Scenario() runs the agents as every shipped scenario."""
    assert config.load(path).agent == Scenario().agent


@pytest.mark.parametrize(
    ("overrides", "field", "says"),
    [
        ({"netem.profile.p": 1.5}, "netem.profile.p", "<= 1"),
        ({"netem.profile.rate_kbit": -1.0}, "netem.profile.rate_kbit", ">= 0"),
        ({"agent.method": "kmeans"}, "agent.method", "voronoi, kmedoids"),
        ({"agent.rho_ff": 1.0}, "agent.rho_ff", "> 1"),
        ({"agent.dwell_time": 0.0}, "agent.dwell_time", "> 0"),
        ({"agent.unreachable_rest": -5.0}, "agent.unreachable_rest", "> 0"),
        ({"run.agents": 0}, "run.agents", ">= 1"),
        ({"world.dt": "fast"}, "world.dt", "number"),
        ({"netem.line_of_sight": 1}, "netem.line_of_sight", "true or false"),
        ({"netem.profil": {}}, "netem.profil", "unknown key"),
        ({"agent.extra_thing": 3}, "agent.extra_thing", "unknown key"),
        ({"netem.links": [{"src": 0, "dst": 1, "profile": {"loss": "sometimes"}}]},
         "netem.links[0].profile.loss", "none, bernoulli, gemodel"),
        ({"zenoh.connect": "tcp/1.2.3.4:7447"}, "zenoh.connect", "list"),
        ({"agent.alloc_latency": "soon"}, "agent.alloc_latency", "neither a number nor"),
        ({"agent.alloc_latency": -1.0}, "agent.alloc_latency", ">= 0"),
        ({"agent.replan": "never"}, "agent.replan", "paper, immediate"),
        ({"agent.planning_medoid": "centre"}, "agent.planning_medoid", "uav, cell"),
        ({"agent.planning_metric": "euclidean"}, "agent.planning_metric", "path, partition"),
    ],
)
def test_bad_fields_are_named(overrides: dict, field: str, says: str) -> None:
    with pytest.raises(ConfigError) as err:
        config.replace(Scenario(), overrides)
    assert err.value.field == field
    assert says in str(err.value)


def test_bad_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        config.load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[run\nagents = 3\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        config.load(bad)


def test_overrides_apply_on_top_of_the_file(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[agent]\nmethod = "kmedoids"\n[netem]\ncomm = "glob"\n')
    s = config.load(path, {"netem.comm": "loc", "run.seed": 4})
    assert (s.agent.method, s.netem.comm, s.run.seed) == ("kmedoids", "loc", 4)


def test_user_methods_can_be_allowed() -> None:
    config.extend_choices("agent.method", "my_partition")
    assert config.replace(Scenario(), {"agent.method": "my_partition"}).agent.method == \
        "my_partition"


def test_set_flags_are_read_as_toml_else_as_strings() -> None:
    from swarm.cliutil import parse_settings

    got = parse_settings(["agent.replan=immediate", "agent.alloc_latency=1.1",
                          'agent.alloc_latency="paper"', "agent.turn_cost=false"])
    assert got == {"agent.replan": "immediate", "agent.alloc_latency": "paper",
                   "agent.turn_cost": False}
    sc = config.replace(Scenario(), parse_settings(["agent.alloc_latency=1.1"]))
    assert sc.agent.alloc_latency == 1.1
