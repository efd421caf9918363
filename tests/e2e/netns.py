"""Hosts for end-to-end tests: network namespaces joined to a hub by veth pairs.

``star(n)`` makes a hub namespace and ``n`` spokes, spoke k linked to the hub over its own
/30 (hub 169.254.(77+k).1, spoke .2), so processes in different namespaces reach each other
only through those links, as on separate hosts. Skips the test, with the reason, where
namespaces cannot be made (not root, no iproute2, or a sandbox that forbids them).
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.paths import ROOT


@dataclass(frozen=True)
class Star:
    hub: str
    spokes: tuple[str, ...]

    def hub_address(self, k: int) -> str:
        """The hub's address on spoke k's link."""
        return f"169.254.{77 + k}.1"

    def spoke_address(self, k: int) -> str:
        return f"169.254.{77 + k}.2"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


@contextmanager
def star(spokes: int) -> Iterator[Star]:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2")
    tag = secrets.token_hex(3)
    hub, ends = f"swh-{tag}", tuple(f"sw{k}-{tag}" for k in range(spokes))
    made = [hub, *ends]
    try:
        for ns in made:
            _ip("netns", "add", ns)
        net = Star(hub, ends)
        for k, ns in enumerate(ends):
            a, b = f"vh{k}{tag}", f"vs{k}{tag}"
            _ip("link", "add", a, "netns", hub, "type", "veth", "peer", "name", b, "netns", ns)
            for where, dev, addr in ((hub, a, net.hub_address(k)), (ns, b, net.spoke_address(k))):
                _ip("-n", where, "addr", "add", f"{addr}/30", "dev", dev)
                _ip("-n", where, "link", "set", dev, "up")
        for ns in made:
            _ip("-n", ns, "link", "set", "lo", "up")
    except (subprocess.CalledProcessError, OSError) as exc:
        _remove(made)
        detail = getattr(exc, "stderr", "") or str(exc)
        pytest.skip(f"cannot create network namespaces here: {detail.strip()}")
    try:
        yield net
    finally:
        _remove(made)


def _remove(namespaces: list[str]) -> None:
    for ns in namespaces:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def start_in(ns: str, log: Path, *argv: str) -> subprocess.Popen:
    """``python *argv`` in namespace ``ns``, from the repository, output to ``log``."""
    cmd = ["ip", "netns", "exec", ns, sys.executable, *argv]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=open(log, "wb"),  # noqa: SIM115
                            stderr=subprocess.STDOUT, start_new_session=True)


def stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
