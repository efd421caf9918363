"""Every Zenoh key expression of a run. Nothing else in the project spells a key.

All keys live under ``swarm/<run>/`` so that two swarms can share one Zenoh network.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
ROLES = ("world", "netem", "agent", "launch", "replay", "view")


def check_run_id(run: str) -> str:
    if not _RUN_ID.match(run):
        raise ValueError(f"run id {run!r} must be 1-64 characters of A-Z a-z 0-9 _ -")
    return run


@dataclass(frozen=True)
class Keys:
    run: str

    def __post_init__(self) -> None:
        check_run_id(self.run)

    @property
    def root(self) -> str:
        return f"swarm/{self.run}"

    # world
    @property
    def clock(self) -> str:
        return f"{self.root}/world/clock"

    @property
    def poses(self) -> str:
        return f"{self.root}/world/poses"

    @property
    def coverage(self) -> str:
        return f"{self.root}/world/coverage"

    @property
    def world_info(self) -> str:
        return f"{self.root}/world/info"

    # per UAV
    def tick(self, uav: int | str) -> str:
        """Agent i's AgentTick: the tick, its own pose and scan (no read access to others')."""
        return f"{self.root}/uav/{uav}/tick"

    def answer(self, uav: int | str) -> str:
        """Agent i's Answer of a tick: its command (for the world) and packets (for netem)."""
        return f"{self.root}/uav/{uav}/answer"

    def status(self, uav: int | str) -> str:
        return f"{self.root}/uav/{uav}/status"

    # network emulation
    def rx(self, uav: int | str) -> str:
        return f"{self.root}/net/rx/{uav}"

    @property
    def net_done(self) -> str:
        return f"{self.root}/net/done"

    # live view: each owner's visual stream, for `swarm view`
    @property
    def view_world(self) -> str:
        return f"{self.root}/view/world"

    @property
    def view_netem(self) -> str:
        return f"{self.root}/view/netem"

    def view_uav(self, uav: int | str) -> str:
        return f"{self.root}/view/uav/{uav}"

    def view_streams(self) -> tuple[str, ...]:
        """What a viewer subscribes to: every owner's stream."""
        return self.view_world, self.view_netem, self.view_uav("*")

    # control and liveness
    @property
    def stop(self) -> str:
        return f"{self.root}/ctl/stop"

    def alive(self, role: str, instance: str | int = "*") -> str:
        """One liveliness token key per process instance (same-key tokens would merge)."""
        if role not in ROLES and role != "*":
            raise ValueError(f"unknown role {role!r}")
        return f"{self.root}/ctl/alive/{role}/{instance}"

    def alive_all(self) -> str:
        return f"{self.root}/ctl/alive/**"

    # parsing
    def uav_of(self, key: str) -> int:
        """The UAV id in a per-UAV key (``.../uav/3/answer``, ``.../net/rx/3``)."""
        tail = key[len(self.root) + 1:] if key.startswith(self.root + "/") else ""
        parts = tail.split("/")
        if len(parts) == 3 and parts[0] == "uav":
            return int(parts[1])
        if len(parts) == 3 and parts[0] == "net" and parts[1] == "rx":
            return int(parts[2])
        raise ValueError(f"not a per-UAV key of run {self.run}: {key!r}")

    def alive_of(self, key: str) -> tuple[str, str]:
        """(role, instance) of a liveliness key."""
        prefix = f"{self.root}/ctl/alive/"
        if not key.startswith(prefix):
            raise ValueError(f"not a liveliness key of run {self.run}: {key!r}")
        role, _, instance = key[len(prefix):].partition("/")
        return role, instance
