"""launch/child.py: the launcher's children get the arguments typer would give them."""

from __future__ import annotations

from pathlib import Path

import pytest

import agent.cli
import worldsim.cli
from launch.child import ROLES, ArgvError, parse
from launch.router import router
from launch.supervise import swarm_command


def test_options_take_their_types_and_defaults():
    kw = parse(agent.cli.agent, ["--id", "2", "--scenario", "c.toml", "--out", "runs/x"])
    assert kw["uav"] == 2 and kw["scenario"] == "c.toml" and kw["out"] == "runs/x"
    assert kw["rejoin"] is False and kw["connect"] is None and kw["run"] is None
    world = parse(worldsim.cli.world, ["--out", "d", "--max-time", "3"])
    assert world["out"] == Path("d") and world["max_time"] == 3.0 and world["listen"] == []


def test_a_flag_sets_a_bool_and_a_list_option_repeats():
    assert parse(agent.cli.agent, ["--id", "0", "--rejoin"])["rejoin"] is True
    kw = parse(worldsim.cli.world, ["--connect", "tcp/a:1", "--connect", "tcp/b:2"])
    assert kw["connect"] == ["tcp/a:1", "tcp/b:2"]
    assert parse(router, ["--listen", "tcp/127.0.0.1:1"])["listen"] == ["tcp/127.0.0.1:1"]


def test_a_list_default_is_not_shared_between_calls():
    parse(worldsim.cli.world, ["--connect", "tcp/a:1"])
    assert parse(worldsim.cli.world, [])["connect"] == []


@pytest.mark.parametrize("argv, says", [
    (["--bogus", "1"], "--bogus"), (["--id"], "needs a value"), (["--id", "x"], "--id"),
    (["--scenario", "c.toml"], "uav"),
])
def test_a_bad_argv_is_refused(argv, says):
    with pytest.raises(ArgvError, match=says):
        parse(agent.cli.agent, argv)


def test_the_launcher_starts_its_children_through_it():
    for role in ROLES:
        assert swarm_command(role, "--x")[1:4] == ["-m", "launch.child", role]
    assert swarm_command("report", "r")[1:3] == ["-m", "launch.cli"]
