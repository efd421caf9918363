"""One swarm across two 'hosts': network namespaces joined by a veth pair.

Host A runs the router, the world and netem; host B runs the agents, which reach the router
only through the link-local veth link: once open, once as the README's secure recipe (access
control, a password per process, TLS). Skipped, with the reason, where namespaces cannot be
made (tests/e2e/netns.py).
"""

from __future__ import annotations

import secrets
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm import config
from swarm.logs import LogReader
from tests.e2e.netns import star, start_in, stop
from tests.e2e.tlscerts import make_certs
from tests.paths import ROOT, SCENARIOS

HOST_A, HOST_B = "169.254.77.1", "169.254.77.2"  # star(1): the hub and its one spoke


@pytest.fixture()
def hosts() -> Iterator[tuple[str, str]]:
    with star(1) as net:
        assert (net.hub_address(0), net.spoke_address(0)) == (HOST_A, HOST_B)
        yield net.hub, net.spokes[0]


def _start(ns: str, log: Path, *args: str) -> subprocess.Popen:
    return start_in(ns, log, "-m", "launch.cli", *args)


def _secure(tmp: Path, run: str, endpoint: str) -> tuple[list[str], dict[str, object]]:
    """The README's secure recipe: `swarm secure init` with TLS (a CA made here); the router's
    arguments and the scenario settings that make every process authenticate over TLS."""
    certs = make_certs(tmp, HOST_A)
    out = tmp / "secure"
    subprocess.run([sys.executable, "-m", "launch.cli", "secure", "init", "--agents", "2",
                    "--run", run, "--out", str(out), "--listen", endpoint,
                    "--tls-cert", str(certs["router"]), "--tls-key", str(certs["router-key"])],
                   cwd=ROOT, check=True, capture_output=True, timeout=60)
    return (["--config", str(out / "router.json5")],
            {"zenoh.credentials": str(out / "credentials"), "zenoh.tls.root_ca": str(certs["ca"])})


@pytest.mark.parametrize("secure", [False, True], ids=["open", "acl-tls"])
def test_agents_on_another_host_explore_through_the_router(hosts: tuple[str, str],
                                                           tmp_path: Path, secure: bool) -> None:
    ns_a, ns_b = hosts
    run = f"hosts-{secrets.token_hex(3)}"
    endpoint = f"{'tls' if secure else 'tcp'}/{HOST_A}:7447"
    router_args, overrides = (_secure(tmp_path, run, endpoint) if secure
                              else (["--listen", endpoint], {}))
    scenario = config.load(SCENARIOS / "small.toml",
                           {"run.id": run, "run.agents": 2, **overrides})
    cfg = tmp_path / "config.toml"
    cfg.write_text(config.to_toml(scenario))
    out_a, out_b = tmp_path / "host-a", tmp_path / "host-b"
    out_a.mkdir()
    out_b.mkdir()
    common = ["--scenario", str(cfg), "--connect", endpoint]
    procs = [_start(ns_a, tmp_path / "router.log", "router", *router_args)]
    try:
        time.sleep(1.0)
        procs.append(_start(ns_a, tmp_path / "netem.log", "netem", *common, "--out", str(out_a)))
        for i in range(2):
            procs.append(_start(ns_b, tmp_path / f"agent-{i}.log", "agent", "--id", str(i),
                                *common, "--out", str(out_b)))
        world = _start(ns_a, tmp_path / "world.log", "world", *common, "--out", str(out_a))
        procs.append(world)
        assert world.wait(timeout=240) == 0, (tmp_path / "world.log").read_text()[-2000:]
    finally:
        stop(procs)
    coverage = [r.data["fraction"] for r in LogReader(out_a / "world.mcap").records(
        ["/world/coverage"])]
    assert max(coverage) >= scenario.run.goal
    for i in range(2):  # the agents really ran on host B and talked through netem on host A
        statuses = list(LogReader(out_b / f"agent-{i}.mcap").records(["/agent/status"]))
        assert statuses and statuses[-1].data["merged_batches"] > 0
    delivered = [r for r in LogReader(out_a / "netem.mcap").records(["/netem/messages"])
                 if r.data["delivered"]]
    assert {(r.data["src"], r.data["dst"]) for r in delivered} == {(0, 1), (1, 0)}
