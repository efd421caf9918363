"""Scenario configuration: frozen dataclasses, loaded from TOML, validated field by field.

Every error names the dotted field (``netem.profile.p``) and what is allowed; unknown keys are
rejected, never ignored, because a misspelt key silently falling back to a default is the
worst kind of experiment bug. Where the paper leaves a value open, the default here is the
documented choice and the scenario file may change it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union


class ConfigError(ValueError):
    """A bad configuration value; ``field`` is its dotted path."""

    def __init__(self, field_path: str, problem: str) -> None:
        super().__init__(f"{field_path}: {problem}")
        self.field = field_path
        self.problem = problem


def _choices(*names: str) -> dict[str, Any]:
    return {"choices": list(names)}


def _range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           ) -> dict[str, Any]:
    return {"range": (lo, hi, lo_open)}


# User-registered methods are added to these lists (see ``extend_choices``).
_CHOICES: dict[str, list[str]] = {}


def extend_choices(field_path: str, name: str) -> None:
    """Allow one more value for a choice field, e.g. a user's own partition method."""
    _CHOICES.setdefault(field_path, [])
    if name not in _CHOICES[field_path]:
        _CHOICES[field_path].append(name)


def choices(field_path: str) -> list[str]:
    """Every value a choice field allows now: the built-in ones, then the registered ones."""
    *parents, leaf = field_path.split(".")
    cls: Any = Scenario
    for name in parents:
        cls = typing.get_type_hints(cls)[name]
    f = {f.name: f for f in dataclasses.fields(cls)}[leaf]
    return list(f.metadata.get("choices", ())) + _CHOICES.get(field_path, [])


@dataclass(frozen=True)
class TlsSettings:
    """A client's TLS files (``tls/HOST:PORT`` endpoints); empty means unused."""

    root_ca: str = ""
    """CA certificate (PEM) that signed the router's certificate."""
    certificate: str = ""
    """This client's certificate (PEM), for a router that requires mutual TLS."""
    private_key: str = ""


@dataclass(frozen=True)
class ZenohSettings:
    """Zenoh session settings. ``extra`` pairs are inserted verbatim as JSON5, last."""

    mode: str = field(default="client", metadata=_choices("client", "peer", "router"))
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    extra: tuple[tuple[str, str], ...] = ()
    access_control: bool = True
    """``swarm launch``: run the router under a generated access control (swarm/security.py),
    each process authenticated as its own user. False: an open router, as before."""
    credentials: str = ""
    """A ``user:password`` file, or a directory of ``<user>.txt`` such files: each process
    authenticates as ``user`` (default: its own name, world, netem, agent-<id>, launch)."""
    user: str = ""
    tls: TlsSettings = TlsSettings()


@dataclass(frozen=True)
class RunSettings:
    id: str = "run"
    seed: int = field(default=0, metadata=_range(0))
    agents: int = field(default=3, metadata=_range(1, 64))
    max_time: float = field(default=900.0, metadata=_range(0, lo_open=True))
    """Simulated seconds before the run is stopped."""
    goal: float = field(default=0.95, metadata=_range(0, 1, lo_open=True))
    """Ground-truth coverage that ends the run (the paper's T_tot uses 95%)."""
    realtime: float = field(default=0.0, metadata=_range(0))
    """0: lockstep as fast as the machine allows; R > 0: ticks paced at R x wall clock."""
    start_timeout: float = field(default=60.0, metadata=_range(0, lo_open=True))
    liveness_timeout: float = field(default=5.0, metadata=_range(0, lo_open=True))
    """Wall seconds of silence after which a process is declared lost (realtime mode)."""
    hung_timeout: float = field(default=120.0, metadata=_range(0, lo_open=True))
    """Lockstep: wall seconds an agent whose liveliness token is still there may leave a tick
    unanswered before its UAV is declared lost (a hung process; generous, because one
    allocation on a loaded machine can take seconds)."""
    netem_timeout: float = field(default=30.0, metadata=_range(0))
    """Wall seconds a lockstep world waits for a lost netem to come back before it carries on
    without deliveries (0: carry on at once)."""
    log_flush: float = field(default=2.0, metadata=_range(0, lo_open=True))
    """Simulated seconds between MCAP chunk flushes, so a killed process leaves readable logs."""
    plugins: tuple[str, ...] = ()
    """Modules every process imports before it validates the scenario, to register a user's
    own methods (swarm/plugins.py); each host of a swarm needs them on its path."""


BRAKE_FRACTION = 0.5
"""Share of world.max_accel the speed profile plans to brake with: the rest is kept for
cancelling sideways velocity, which limit_velocity serves first; with 0.8 UAVs overshot path
ends by a quarter of a metre after turns. The agents plan their stopping points with it too."""


@dataclass(frozen=True)
class WorldSettings:
    name: str = "maze"
    """``maze``, ``subt``, ``small``, or a path to a box-list JSON or an occupancy PNG."""
    seed: int = field(default=7, metadata=_range(0))
    """Generation seed of procedural worlds (fixed by default: every user explores one map)."""
    dt: float = field(default=0.1, metadata=_range(0, 1, lo_open=True))
    sense_every: int = field(default=2, metadata=_range(1))
    """Ticks between two scans of a UAV (choice: 2, i.e. 5 Hz at dt 0.1, for the world-side
    budget of 30 ms of wall time per simulated second with 3 UAVs in SubT)."""
    sense_range: float = field(default=4.0, metadata=_range(0, lo_open=True))
    rays_h: int = field(default=72, metadata=_range(1, 4096))
    """Azimuths per scan over 360 degrees (choice: 72, a 5 degree step)."""
    rays_v: int = field(default=12, metadata=_range(1, 512))
    """Elevations per scan (choice: 12, a 10 degree step over fov_v_deg): 864 rays a scan."""
    fov_v_deg: float = field(default=120.0, metadata=_range(0, 180))
    """Vertical fan about the horizon: +-60 degrees from 1.25 m reaches the floor and the
    ceiling of a 3.2 m world within 4 m (they need 18 and 29 degrees)."""
    ray_rotation: bool = True
    """Shift each scan's grid by R2 low-discrepancy fractions of a step (golden-ratio style),
    so sparse scans interleave and coverage fills densely over time."""
    max_speed: float = field(default=1.3, metadata=_range(0, lo_open=True))
    max_accel: float = field(default=3.0, metadata=_range(0, lo_open=True))
    """Choice: with max_speed 1.3 and the slow-down for turns this averages 1.13 m/s along a
    path of 2.5-4.5 m legs with 90 degree turns (paper: 1.1 m/s average). 3 m/s^2 is well
    within a quadrotor's means and keeps path tracking tight: with 2.0, UAVs turning at speed
    grazed walls."""
    uav_radius: float = field(default=0.25, metadata=_range(0, lo_open=True))
    start_jitter: float = field(default=0.3, metadata=_range(0))
    """Metres: each UAV starts at a seeded random point within this distance (in x, y) of its
    world start, with a seeded random heading, so runs with different run.seed differ the way
    the paper's repeated Gazebo runs did. 0 with the same seed gives the world's exact starts."""
    coverage_voxel: float = field(default=0.1, metadata=_range(0, lo_open=True))
    image_resolution: float = field(default=0.1, metadata=_range(0, lo_open=True))
    """Metres per pixel of an occupancy-image world."""
    image_height: float = field(default=3.2, metadata=_range(0, lo_open=True))


@dataclass(frozen=True)
class AgentSettings:
    method: str = field(default="voronoi", metadata=_choices("voronoi", "kmedoids"))
    metric: str = field(default="geodesic", metadata=_choices("geodesic", "euclidean"))
    ext: str = field(default="ext", metadata=_choices("std", "ext", "samp"))
    alloc_period: float = field(default=1.0, metadata=_range(0, lo_open=True))
    replan: str = field(default="paper", metadata=_choices("paper", "immediate"))
    """When a UAV's partition is recomputed. ``paper`` (III-B: "the planning stage is
    decoupled from the allocation stage"): every alloc_period only; a UAV whose target is done
    in between picks the next from its last partition, the frontiers it has discovered since
    given to it by the paper's rule (adjacent to its part, or nearer its medoid than any
    other). ``immediate``: also at once whenever the target is done, so the partition is never
    older than the target."""
    alloc_latency: float | str = field(default=0.0, metadata={**_range(0), **_choices("paper")})
    """Simulated seconds from an allocation's start until it takes effect (the UAV flies its
    previous plan meanwhile): a number, or ``paper``, Table III's tau per configuration
    (3e-4 s for Voronoi-Std, 1.1 s for every other). Choice: 0, the allocation takes effect in
    the tick it is computed."""
    planning_medoid: str = field(default="uav", metadata=_choices("uav", "cell"))
    """The medoid of a Voronoi part in the planning score (w_medoid): ``uav``, the UAV's own
    M node (the paper: UAVs act as medoids), or ``cell``, the closeness medoid of the UAV's
    Voronoi cell of G_ext (what "avoids planning toward overly peripheral regions" needs to
    mean anything for Voronoi). K-medoid parts keep their cluster medoid either way."""
    planning_metric: str = field(default="path", metadata=_choices("path", "partition"))
    """Distances a target's planning score is measured in. ``path`` (default; the paper:
    Dijkstra 1 on G_uav runs "in all cases" and its matrix is what planning reads, while
    ``agent.metric`` names how the graph is partitioned): graph path lengths, whatever the
    partition's metric. ``partition``: the allocation's metric, so a Euclidean run scores
    targets by straight-line distance (the previous reading). Same for geodesic runs."""
    extension_targets: bool = False
    """Whether F nodes added by an extension may be targets. Choice: no; they are undiscovered
    GES of unknown reachability that shape the partition."""
    voxel: float = field(default=0.1, metadata=_range(0, lo_open=True))
    ges_size: float = field(default=2.0, metadata=_range(0, lo_open=True))
    explored_fraction: float = field(default=0.97, metadata=_range(0, 1, lo_open=True))
    """Known share of its voxels that makes a GES explored. Choice: Dong et al. use 0.85;
    with a 95% coverage goal that ended runs at 89-92%, and 0.95 left SubT Loc runs with every
    GES finished at 94.5% coverage (0.98 was slower still). Most GES end earlier, by the
    seen rule (seen_tolerance): what they still hide cannot be seen (walls, rock)."""
    history_spacing: float = field(default=2.0, metadata=_range(0, lo_open=True))
    """X of Algorithm 1: a History node is added when the UAV is this far from all others."""
    rho_ff: float = field(default=1.5, metadata=_range(1, lo_open=True))
    """Penalty on extension F-F edges (the paper only says rho_FF > 1)."""
    w_uav: float = field(default=1.0, metadata=_range(0))
    w_medoid: float = field(default=0.5, metadata=_range(0))
    kmedoids_iters: int = field(default=20, metadata=_range(1))
    samp_samples: int = field(default=8, metadata=_range(0))
    """GES sampled per UAV window by `samp`: a 4 m window holds about 33 GES centres of 2 m,
    and quasi-planar worlds use one or two layers of them, so 8 samples cover a good share of a
    window without flooding the graph with unverified nodes."""
    samp_window: float = field(default=4.0, metadata=_range(0, lo_open=True))
    knowledge_timeout: float = field(default=60.0, metadata=_range(0, lo_open=True))
    """Simulated seconds after which a silent peer is no longer allocated work."""
    share_period: float = field(default=1.0, metadata=_range(0, lo_open=True))
    """Simulated seconds between two beacons (records and version vector) and between two
    batches of own observations."""
    resend_after: float = field(default=3.0, metadata=_range(0, lo_open=True))
    """Simulated seconds a peer in contact may leave batches unacknowledged before they are
    sent to it again (the clock restarts whenever the peer's version vector moves). Choice:
    three share periods, so a batch in flight has a few of the peer's beacons to be
    acknowledged in."""
    contact_timeout: float = field(default=1.5, metadata=_range(0, lo_open=True))
    """A peer heard within this many simulated seconds is taken to be in range and sent, by
    unicast, the batches it lacks. Choice: one and a half share periods: a peer stays in
    contact until its next beacon is half a period overdue."""
    dwell_time: float = field(default=2.0, metadata=_range(0, lo_open=True))
    """Simulated seconds a UAV scans at its target GES at most: then, having come to know less
    than a tenth of what was left to see there (the explorer's DWELL_MIN_GAIN), it gives up on
    the rest from there (from inside the GES: deemed infeasible); still learning, it sets the
    target aside for unreachable_rest. Choice: 10 scans at 5 Hz. A safety net
    since GES end when seen (seen_tolerance) or visited (visit_tolerance) and targets are
    viewed from viewpoints: 0-2% of targets end so (seed 0, maze and SubT)."""
    unreachable_rest: float = field(default=5.0, metadata=_range(0, lo_open=True))
    """Simulated seconds a target the UAV found no path to (or set aside) rests before it is
    tried again; a UAV that dwelt at a GES's edge sets the GES aside as long. Choice: five
    allocation periods."""
    seen_tolerance: float = field(default=0.01, metadata=_range(0, 1))
    """A FRONTIER GES is explored ("seen") when its unknown voxels with a known-free face
    neighbour (the ones a ray can still reach) are at most this share of its voxels, and fewer
    than its free voxels (so a GES a few rays merely grazed stays open). Choice: 0.01, 80
    voxels of a 2 m GES, a patch of wall surface the rays' gaps left: at the 2 s dwell rule's
    give-ups, 12 of 16 GES held fewer (maze, a lone UAV). Voxels inside walls never count."""
    visit_tolerance: float = field(default=0.03, metadata=_range(0, 1))
    """A UAV that has flown to its target's last viewpoint (no other one sees more of it)
    deems the GES explored there, without hovering, when its frontier voxels are at most this
    share of its voxels. Choice: 0.03, 240 voxels of a 2 m GES: what a UAV at its viewpoint
    still counts is mostly wall edges its rays graze (maze seed 0: a median ~1.5% at the
    dwell's give-ups, in line of sight of the UAV for none of them). Dong et al. deem a GES
    explored at 15% of it unknown, viewpoint gain aside."""
    view_distance: float = field(default=2.0, metadata=_range(0, lo_open=True))
    """Metres from a target's remaining frontier voxel within which a UAV's viewpoint lies
    (with line of sight to it, possibly outside the GES). Choice: half the sensing range, where
    a 5 degree ray fan is 17 cm apart; Dong et al. put viewpoints 1.7-2.2 m from a GES."""
    no_path_tries: int = field(default=3, metadata=_range(1))
    """Times a UAV finds no path to a target (or a far target's legs stall) before it deems
    the target infeasible for good and tells its peers; earlier failures only set it aside for
    unreachable_rest. Choice: 3, so a frontier with no path cannot keep a swarm cycling."""
    turn_cost: bool = True
    """Whether the next-target score adds the braking detour a turn costs at the current
    speed: (1 - cos turn) / 2 * v^2 / brake metres (a full reversal at 1.3 m/s: ~1.1 m), so a
    UAV is not sent back and forth across a tunnel. False: distances alone (the paper's
    score)."""
    fly_through: bool = True
    """Whether the final leg to a target runs on past its viewpoint toward the target after it
    (as far as the UAV brakes from full speed, where that is in line of sight), so the UAV
    slows there only as much as the turn to the next target asks, and flies on when the
    target is done in passing. False: it brakes to a stop at every viewpoint, as a path's end
    asks. The paper's UAVs fly continuous trajectories at 1.1 m/s (Table I)."""
    safety_margin: float = field(default=0.2, metadata=_range(0))
    """Metres of clearance planned beyond the UAV radius (path following is not exact)."""


@dataclass(frozen=True)
class LinkProfile:
    """One directed link's impairments, in the spirit of tc-netem (times in simulated s)."""

    loss: str = field(default="none", metadata=_choices("none", "bernoulli", "gemodel"))
    p: float = field(default=0.0, metadata=_range(0, 1))
    """Bernoulli loss probability, or Gilbert-Elliott good->bad transition probability."""
    r: float = field(default=1.0, metadata=_range(0, 1))
    """Gilbert-Elliott bad->good transition probability."""
    loss_bad: float = field(default=1.0, metadata=_range(0, 1))
    """Gilbert-Elliott loss probability in the bad state (netem's 1-h)."""
    loss_good: float = field(default=0.0, metadata=_range(0, 1))
    """Gilbert-Elliott loss probability in the good state (netem's 1-k)."""
    delay: float = field(default=0.0, metadata=_range(0))
    jitter: float = field(default=0.0, metadata=_range(0))
    jitter_dist: str = field(default="uniform", metadata=_choices("uniform", "normal"))
    duplicate: float = field(default=0.0, metadata=_range(0, 1))
    rate_kbit: float = field(default=0.0, metadata=_range(0))
    """Token-bucket rate; 0 means unlimited."""
    queue_bytes: int = field(default=4_000_000, metadata=_range(1))


@dataclass(frozen=True)
class LinkOverride:
    src: int = field(default=0, metadata=_range(0))
    dst: int = field(default=0, metadata=_range(0))
    profile: LinkProfile = LinkProfile()


@dataclass(frozen=True)
class NetemSettings:
    comm: str = field(default="loc", metadata=_choices("loc", "glob"))
    r_c: float = field(default=6.0, metadata=_range(0, lo_open=True))
    line_of_sight: bool = False
    profile: LinkProfile = LinkProfile()
    links: tuple[LinkOverride, ...] = ()


@dataclass(frozen=True)
class Scenario:
    run: RunSettings = RunSettings()
    world: WorldSettings = WorldSettings()
    agent: AgentSettings = AgentSettings()
    netem: NetemSettings = NetemSettings()
    zenoh: ZenohSettings = ZenohSettings()


# --------------------------------------------------------------------------- loading


def load(path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load a scenario TOML file, apply dotted overrides (``{"agent.method": "kmedoids"}``)."""
    return from_dict(read(path), overrides)


def read(path: str | Path) -> dict[str, Any]:
    """A scenario file's raw tables, not yet validated (plugins are loaded in between)."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(str(path), "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), f"not valid TOML: {exc}") from None


def from_dict(data: dict[str, Any], overrides: dict[str, Any] | None = None) -> Scenario:
    data = _deep_copy(data)
    for dotted, value in (overrides or {}).items():
        _set_dotted(data, dotted, value)
    return _build(Scenario, data, "")


def replace(scenario: Scenario, overrides: dict[str, Any]) -> Scenario:
    """A validated copy of ``scenario`` with dotted overrides applied."""
    return from_dict(to_dict(scenario), overrides)


def to_dict(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(x) for x in obj]
    return obj


def _deep_copy(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _deep_copy(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_deep_copy(x) for x in v]
    return v


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, leaf = dotted.split(".")
    node = data
    for name in parents:
        node = node.setdefault(name, {})
        if not isinstance(node, dict):
            raise ConfigError(dotted, "is not inside a table")
    node[leaf] = value


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(where or "<top>", f"expected a table, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        path = _join(where, unknown[0])
        raise ConfigError(path, f"unknown key; allowed: {', '.join(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        path = _join(where, name)
        kwargs[name] = _convert(hints[name], value, path)
        _validate(fields[name], kwargs[name], path)
    return cls(**kwargs)


def _join(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def _convert(tp: Any, v: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (Union, types.UnionType):
        if v is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        for a in options[:-1]:
            try:
                return _convert(a, v, where)
            except ConfigError:
                continue
        return _convert(options[-1], v, where)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _build(tp, v, where)
    if tp is bool:
        if not isinstance(v, bool):
            raise ConfigError(where, f"expected true or false, got {v!r}")
        return v
    if tp is int:
        if not isinstance(v, int) or isinstance(v, bool):
            raise ConfigError(where, f"expected an integer, got {v!r}")
        return v
    if tp is float:
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ConfigError(where, f"expected a finite number, got {v!r}")
        return float(v)
    if tp is str:
        if not isinstance(v, str):
            raise ConfigError(where, f"expected a string, got {v!r}")
        return v
    if origin is tuple:
        if not isinstance(v, (list, tuple)):
            raise ConfigError(where, f"expected a list, got {v!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], x, f"{where}[{i}]") for i, x in enumerate(v))
        if len(v) != len(args):
            raise ConfigError(where, f"expected {len(args)} values, got {len(v)}")
        return tuple(_convert(a, x, f"{where}[{i}]")
                     for i, (a, x) in enumerate(zip(args, v, strict=True)))
    raise ConfigError(where, f"unsupported type {tp!r}")  # pragma: no cover - schema bug


def _validate(f: dataclasses.Field, value: Any, where: str) -> None:
    choices = list(f.metadata.get("choices", ())) + _CHOICES.get(where.split("[")[0], [])
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
    if "range" in f.metadata and choices and not numeric and value not in choices:
        raise ConfigError(where, f"{value!r} is neither a number nor one of {', '.join(choices)}")
    if choices and value not in choices and not ("range" in f.metadata and numeric):
        raise ConfigError(where, f"{value!r} is not one of {', '.join(choices)}")
    if "range" in f.metadata and numeric:
        lo, hi, lo_open = f.metadata["range"]
        if lo is not None and (value < lo or (lo_open and value == lo)):
            bound = f"> {lo}" if lo_open else f">= {lo}"
            raise ConfigError(where, f"must be {bound}, got {value}")
        if hi is not None and value > hi:
            raise ConfigError(where, f"must be <= {hi}, got {value}")


# --------------------------------------------------------------------------- writing


def to_toml(scenario: Scenario) -> str:
    """The resolved scenario as TOML that ``load`` reads back to an equal Scenario."""
    lines: list[str] = []
    _emit_table(lines, "", to_dict(scenario))
    return "\n".join(lines).strip() + "\n"


def _emit_table(lines: list[str], name: str, table: dict[str, Any]) -> None:
    scalars = {k: v for k, v in table.items() if not _is_table(v) and not _is_table_array(v)}
    if name and (scalars or not table):
        lines.append(f"\n[{name}]")
    for k, v in scalars.items():
        lines.append(f"{k} = {_toml_value(v)}")
    for k, v in table.items():
        sub = _join(name, k)
        if _is_table(v):
            _emit_table(lines, sub, v)
        elif _is_table_array(v):
            for item in v:
                lines.append(f"\n[[{sub}]]")
                _emit_array_item(lines, sub, item)


def _emit_array_item(lines: list[str], name: str, item: dict[str, Any]) -> None:
    for k, v in item.items():
        if not _is_table(v):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in item.items():
        if _is_table(v):
            _emit_table(lines, f"{name}.{k}", v)


def _is_table(v: Any) -> bool:
    return isinstance(v, dict)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        escaped = v.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")
