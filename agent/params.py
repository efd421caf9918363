"""The explorer's parameters, built in one place from the scenario's settings.

The core's parameter classes (``MapParams``, ``FreeSpaceParams``, ``UpdateParams``,
``ShareParams``) carry no defaults for what a scenario chooses, so nothing runs with values
other than a real run's: ``ExplorerParams.build`` derives every one of them from
``AgentSettings`` and ``WorldSettings`` (swarm/config.py and the scenario files are where a
value is chosen and commented). Durations are seconds there and ticks here, converted once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from agent.freespace import FreeSpaceParams
from agent.knowledge import ShareParams
from agent.mapping import MapParams
from agent.update import UpdateParams
from agent.viewpoint import Sight
from swarm.config import BRAKE_FRACTION, AgentSettings, WorldSettings


def to_ticks(seconds: float, dt: float) -> int:
    """Whole ticks of ``dt`` nearest to ``seconds``, at least one. Rounded, not floored:
    2.0 / 0.1 may come out as 19.999..., which must stay 20 ticks."""
    return max(1, round(seconds / dt))


@dataclass(frozen=True)
class ExplorerParams:
    """Everything an ``Explorer`` is parameterised by."""

    settings: AgentSettings
    """The agent's choices that are used as they are (method, metric, extension, weights...)."""
    dt: float
    """Simulated seconds per tick."""
    map: MapParams
    free: FreeSpaceParams
    update: UpdateParams
    share: ShareParams
    alloc_ticks: int
    """Ticks between two periodic allocations."""
    alloc_latency_ticks: int
    """Ticks from an allocation's start until it takes effect (0: in the same tick)."""
    dwell_ticks: int
    """Ticks a UAV scans at its target GES at most before the dwell safety net ends it."""
    unreachable_ticks: int
    """Ticks a target without a path (or set aside) rests before it is tried again."""
    sight: Sight
    """What the UAV's depth sensor covers, for choosing viewpoints (``agent.viewpoint``)."""
    brake: float
    """Deceleration (m/s^2) the UAV can count on, for stopping-point planning: what the
    world's speed profile brakes with."""
    runout: float
    """Length (m) of a final leg's run-on past its viewpoint (``agent.fly_through``): the
    braking distance from full speed and RUNOUT_MARGIN, so the world's profile does not brake
    for the run-on's end before the UAV reaches the viewpoint."""

    @classmethod
    def build(cls, agent: AgentSettings, world: WorldSettings,
              box_min: npt.ArrayLike, box_max: npt.ArrayLike) -> ExplorerParams:
        """The parameters of a run of these settings over the exploration box."""
        dt = world.dt
        alloc_ticks = to_ticks(agent.alloc_period, dt)
        brake = BRAKE_FRACTION * world.max_accel
        return cls(
            settings=agent,
            dt=dt,
            map=MapParams(
                box_min=_vec(box_min),
                box_max=_vec(box_max),
                voxel=agent.voxel,
                ges_size=agent.ges_size,
                explored_fraction=agent.explored_fraction,
            ),
            free=FreeSpaceParams(robot_radius=world.uav_radius + agent.safety_margin),
            update=UpdateParams(history_spacing=agent.history_spacing, link_period=alloc_ticks),
            share=ShareParams(
                beacon_ticks=to_ticks(agent.share_period, dt),
                resend_after=to_ticks(agent.resend_after, dt),
                contact_ticks=to_ticks(agent.contact_timeout, dt),
            ),
            alloc_ticks=alloc_ticks,
            alloc_latency_ticks=round(alloc_latency(agent) / dt),
            dwell_ticks=to_ticks(agent.dwell_time, dt),
            unreachable_ticks=to_ticks(agent.unreachable_rest, dt),
            sight=_sight(world),
            brake=brake,
            runout=world.max_speed**2 / (2 * brake) + RUNOUT_MARGIN,
        )


RUNOUT_MARGIN = 0.1
"""Metres of run-on beyond the braking distance: half a planning cell."""
PAPER_TAU = {("voronoi", "std"): 3e-4}
"""The paper's Table III tau (s) per (method, extension); 1.1 s for every other."""
PAPER_TAU_OTHERS = 1.1


def alloc_latency(agent: AgentSettings) -> float:
    """``agent.alloc_latency`` in seconds: the number, or for ``"paper"`` Table III's tau."""
    if agent.alloc_latency == "paper":
        return PAPER_TAU.get((agent.method, agent.ext), PAPER_TAU_OTHERS)
    return float(agent.alloc_latency)


def _sight(world: WorldSettings) -> Sight:
    """The sensor's cone less half an elevation step at its rims, so a viewpoint reached
    within a planning cell of its centre still has the point in view."""
    step = math.radians(world.fov_v_deg) / world.rays_v
    return Sight(range=world.sense_range, half_fov=math.radians(world.fov_v_deg) / 2 - step / 2)


def _vec(v: npt.ArrayLike) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in np.asarray(v, float).reshape(3))
    return (x, y, z)
