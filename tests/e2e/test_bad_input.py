"""Bad flags, config fields and world files through the real ``swarm`` CLI: one line naming
what is wrong, a non-zero exit, and nothing started (no run directory, no router)."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

FILES = {
    "unknown.toml": "[run]\nagentz = 2\n",
    "type.toml": '[netem]\nr_c = "far"\n',
    "range.toml": "[netem.profile]\nloss = \"bernoulli\"\np = 1.5\n",
    "selflink.toml": "[[netem.links]]\nsrc = 1\ndst = 1\n",
    "zenoh.toml": '[zenoh]\nextra = [["no/such/key", "1"]]\n',
    "broken.toml": "[run\n",
    "nobox.json": '{"walls": []}',
    "badjson.json": "{walls: ",
    "badstart.json": '{"exploration_box": {"min": [0, 0, 0], "max": [5, 5, 3]}, "walls": [],'
                     ' "starts": [[9, 9, 1]]}',
    "notpng.png": "not a png",
    "a-file": "",
}

CASES = [  # (argv, what the one line must name)
    (["launch", "--agents", "abc"], "--agents"),
    (["launch", "--world", "small", "--agents", "9"], "run.agents"),
    (["launch", "--no-such-flag"], "--no-such-flag"),
    (["launch", "--method", "kmeans"], "agent.method"),
    (["launch", "--goal", "1.5"], "run.goal"),
    (["launch", "--realtime", "fast"], "--realtime"),
    (["launch", "--wall-limit", "0"], "--wall-limit"),
    (["launch", "--world", "nosuch.json"], "world.name"),
    (["launch", "--world", "{d}/nobox.json"], "exploration_box"),
    (["launch", "--world", "{d}/badjson.json"], "not valid JSON"),
    (["launch", "--world", "{d}/badstart.json"], "starts[0]"),
    (["launch", "--world", "{d}/notpng.png"], "notpng.png"),
    (["launch", "--scenario", "{d}/unknown.toml"], "run.agentz"),
    (["launch", "--scenario", "{d}/type.toml"], "netem.r_c"),
    (["launch", "--scenario", "{d}/range.toml"], "netem.profile.p"),
    (["launch", "--scenario", "{d}/selflink.toml"], "netem.links[0].dst"),
    (["launch", "--scenario", "{d}/zenoh.toml"], "zenoh.extra"),
    (["launch", "--scenario", "{d}/broken.toml"], "not valid TOML"),
    (["launch", "--scenario", "{d}/missing.toml"], "no such file"),
    (["launch", "--out", "{d}/a-file"], "--out"),
    (["nosuchcommand"], "nosuchcommand"),
    (["agent"], "--id"),
    (["agent", "--id", "7", "--scenario", "small"], "--id"),
    (["agent", "--id", "0", "--scenario", "{d}/unknown.toml"], "run.agentz"),
    (["world", "--world", "{d}/nobox.json"], "exploration_box"),
    (["world", "--mode", "router"], "--mode"),
    (["netem", "--scenario", "{d}/selflink.toml"], "netem.links[0].dst"),
    (["router", "--listen", "bogus"], "--listen"),
    (["worlds", "show", "{d}/notpng.png"], "notpng.png"),
    (["scenario", "show", "nosuch"], "--scenario"),
    (["report", "{d}"], "neither a run directory"),
    (["report", "{d}", "--study", "{d}/nostudy"], "--study"),
    (["replay", "{d}/none.mcap"], "PATH"),
    (["plot", "{d}"], "--png"),
    (["bench", "speed", "--world", "nosuch"], "--world"),
    (["bench", "world", "--world", "nosuch"], "--world"),
    (["bench", "world", "--agents", "0"], "--agents"),
]


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[int, tuple[Path, Path, object]]:
    """Every case run once, four at a time (each is a Python start-up: about a second)."""
    files = tmp_path_factory.mktemp("bad")
    for name, text in FILES.items():
        (files / name).write_text(text)

    def one(n: int) -> tuple[Path, Path, object]:
        cwd = tmp_path_factory.mktemp(f"case{n}")
        args = [a.format(d=files) for a in CASES[n][0]]
        if args[0] == "launch" and "--out" not in args:
            args += ["--out", str(cwd / "run")]
        proc = subprocess.run([sys.executable, "-m", "launch.cli", *args], cwd=cwd,
                              capture_output=True, text=True, timeout=120)
        return files, cwd, proc

    with ThreadPoolExecutor(4) as pool:
        return dict(enumerate(pool.map(one, range(len(CASES)))))


@pytest.mark.parametrize("n", range(len(CASES)), ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_is_one_line_naming_it(n: int, results: dict) -> None:
    files, cwd, proc = results[n]
    names = CASES[n][1]
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and names in lines[0], lines[0]
    assert not (cwd / "run").exists()  # nothing started half-way
    assert not (files / "a-file").is_dir()
