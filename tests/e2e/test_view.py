"""The live view end to end: `swarm launch --view` over real Zenoh, watched by a Foxglove
WebSocket client of the test's own (tests/e2e/foxglove_client.py).

What a client sees must be what the MCAP logs hold (same topics, same schema names, the UAVs
where world.mcap has them at the same simulated time), and the viewer must never hold the
clock: a client that stops reading does not slow the run, a killed viewer does not end it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from launch.viewer import stop_server
from swarm import logs, topics
from swarm.logs import LogReader
from swarm.transport import free_port
from tests.e2e.foxglove_client import FoxgloveClient
from tests.e2e.procs import pids_of, wait_for
from tests.paths import ROOT

pytest.importorskip("foxglove")

VOLATILE = {"tau", "wall_time", "speedup", "log_ends"}


def launch(out: Path, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "launch.cli", "launch", "--world", "small", "--agents", "2",
           "--seed", "3", "--out", str(out), "--quiet", *args]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def finish(proc: subprocess.Popen, timeout: float = 240) -> str:
    _, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-3000:]
    return err


def metrics(run: Path) -> dict:
    return json.loads((run / "metrics.json").read_text())


def results(run: Path) -> dict:
    return {k: v for k, v in metrics(run).items() if k not in VOLATILE}


def world_positions(run: Path) -> dict[float, dict[int, list[float]]]:
    return {round(r.data["t"], 6): {u["uav"]: u["position"] for u in r.data["uavs"]}
            for r in LogReader(run / "world.mcap").records([topics.WORLD_POSES])}


def _t(stamp: dict[str, int]) -> float:
    return round(stamp["sec"] + stamp["nsec"] / 1e9, 6)


@pytest.fixture(scope="module")
def watched(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, FoxgloveClient]:
    out = tmp_path_factory.mktemp("view") / "watched"
    port = free_port()
    proc = launch(out, "--view", "--view-port", str(port))
    client = FoxgloveClient(port).start()
    finish(proc)
    assert wait_for(lambda: client.got.closed, 10), "the viewer did not close at the run's end"
    client.stop()
    assert client.error is None, client.error
    return out, client


def test_a_client_gets_the_run_on_the_mcap_topics_and_schemas(watched) -> None:
    _, client = watched
    got = client.got
    assert got.server_info is not None and got.server_info["op"] == "serverInfo"
    assert "time" in got.server_info["capabilities"]
    expected = {topics.WORLD_SCENE: logs.SCENE_UPDATE, topics.WORLD_COVERAGE: "world.coverage",
                topics.WORLD_POSES: "world.poses", topics.WORLD_COVERAGE_MAP: logs.GRID,
                topics.NETEM_LINKS: logs.SCENE_UPDATE,
                topics.agent_graph(0): logs.SCENE_UPDATE, topics.agent_graph(1): logs.SCENE_UPDATE}
    assert got.topics() == expected
    for topic in expected:
        assert got.on(topic), f"nothing received on {topic}"


def test_the_uavs_a_client_sees_are_where_world_mcap_has_them(watched) -> None:
    run, client = watched
    truth = world_positions(run)
    scenes = [m for _, m in client.got.on(topics.WORLD_SCENE)]
    walls = [e for m in scenes for e in m["entities"] if e["id"] == "walls"]
    assert walls and walls[0]["cubes"], "the walls never reached the client"
    checked = 0
    for m in scenes:
        for e in m["entities"]:
            if e["id"].startswith("uav"):
                t, uav = _t(e["timestamp"]), int(e["id"][3:])
                p = e["spheres"][0]["pose"]["position"]
                assert [p["x"], p["y"], p["z"]] == truth[t][uav], (t, uav)
                checked += 1
    assert checked >= 10
    # the coverage plot's records are world.mcap's own
    logged = {r.t: r.data for r in LogReader(run / "world.mcap").records([topics.WORLD_COVERAGE])}
    for ts, m in client.got.on(topics.WORLD_COVERAGE):
        assert m == logged[m["t"]] and ts == logs.ns(m["t"])
    graph = client.got.on(topics.agent_graph(1))[-1][1]
    assert graph["entities"][0]["id"] == "uav1/graph" and graph["entities"][0]["spheres"]


def test_a_client_that_stops_reading_does_not_slow_the_run(watched, tmp_path: Path) -> None:
    run, _ = watched
    port = free_port()
    stuck_run = tmp_path / "stuck"
    proc = launch(stuck_run, "--view", "--view-port", str(port))
    stuck = FoxgloveClient(port, read=False).start()
    assert stuck.subscribed.wait(90), "the stuck client never subscribed"
    finish(proc)
    stuck.stop()
    # it stopped reading while the stream flowed (10 records: a second of it, on any machine)
    assert len(stuck.got.messages) <= 1 and _forwarded(stuck_run)[0] >= 10
    plain = tmp_path / "plain"  # a viewer nobody watches: no stream is even built
    finish(launch(plain, "--view", "--view-port", str(free_port())))
    assert _forwarded(plain) == (0, 0)
    # what the run computes does not depend on who watches; its pace hardly does (the margin
    # is the noise of a loaded machine: a client able to hold the clock would stall the run)
    assert results(stuck_run) == results(plain) == results(run)
    assert metrics(stuck_run)["speedup"] >= 0.5 * metrics(run)["speedup"]


def test_the_server_drops_for_a_stuck_client_rather_than_wait() -> None:
    """What the viewer relies on: logging to a channel a stuck client is subscribed to never
    blocks, however much piles up (far more than any socket buffer holds), the server goes on
    serving a client that reads, and stopping the server does not wait for the stuck one."""
    import foxglove
    from foxglove.websocket import ServerListener

    subscribed = threading.Semaphore(0)

    class Listener(ServerListener):
        def on_subscribe(self, client: object, channel: object) -> None:
            subscribed.release()

    context = foxglove.Context()
    server = foxglove.start_server(port=0, context=context, server_listener=Listener())
    channel = foxglove.Channel("/big", message_encoding="json", context=context,
                               schema=foxglove.Schema(name="big", encoding="jsonschema",
                                                      data=b'{"type":"object"}'))
    stuck = FoxgloveClient(server.port, read=False, channels=1).start()
    try:
        assert stuck.subscribed.wait(10) and subscribed.acquire(timeout=10)
        blob = b'{"pad":"' + b"x" * 100_000 + b'"}'
        start = time.monotonic()
        for _ in range(1000):  # 100 MB
            channel.log(blob)
        assert time.monotonic() - start < 10, "logging waited for the stuck client"
        reader = FoxgloveClient(server.port, channels=1).start()
        assert reader.subscribed.wait(10) and subscribed.acquire(timeout=10)
        channel.log(b'{"pad":"late"}')
        assert wait_for(lambda: bool(reader.got.messages), 10), "the reader got nothing"
        reader.stop()
        start = time.monotonic()  # nor does the viewer wait long to stop its server at the end
        stop_server(server, wait=1.0)
        assert time.monotonic() - start < 3
    finally:
        stuck.stop()
    assert len(stuck.got.messages) <= 1


def _forwarded(run: Path) -> tuple[int, int]:
    """Records and kilobytes the run's viewer forwarded, from its last line."""
    last = (run / "logs" / "view.log").read_text().strip().splitlines()[-1]
    records, kilobytes = last.split("forwarded ")[1].split()[0:3:2]
    return int(records), int(kilobytes.lstrip("("))


def test_killing_the_viewer_leaves_the_run_to_finish_at_its_goal(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    port = free_port()
    proc = launch(out, "--view", "--view-port", str(port))
    client = FoxgloveClient(port).start()
    assert wait_for(lambda: bool(client.got.on(topics.WORLD_SCENE)), 90), "nothing was viewed"
    marker = f"view --scenario {out}/config.toml"
    assert wait_for(lambda: bool(pids_of(marker)), 10)
    os.kill(pids_of(marker)[0], signal.SIGKILL)
    seen_t = max(_t(e["timestamp"]) for _, m in client.got.on(topics.WORLD_SCENE)
                 for e in m["entities"])
    err = finish(proc)
    client.stop()
    m = metrics(out)
    assert m["T_tot"] is not None and m["stop_reason"] == "goal" and m["sim_time"] > seen_t
    assert m["failed_processes"] == [] and m["lost_processes"] == []
    assert "the viewer died" in err
    assert not pids_of(str(out)), "a process of the run was left behind"
