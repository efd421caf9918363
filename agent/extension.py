"""Graph extensions run before each allocation (paper III-D): Std, Ext (Algorithm 2) and Samp.

An extension returns a new graph and never edits its input: the extended graph lives for one
allocation only and is never shared (paper III-B).

Readings of steps the paper leaves open:

* Ext candidates are undiscovered GES (stage 1) in the 18-neighbourhood of a frontier GES of the
  input graph (sharing a face or an edge; corners excluded) that have no node in the graph.
* P_F(c) is every frontier GES-adjacent to c; P_H(c) is every H or M graph-neighbour of those
  frontiers (M nodes are mobile H nodes, III-A). "LargestConnectedComponent(U) = U" is read as:
  the subgraph of the input graph induced by U = P_F | P_H is connected, i.e. the parents meet
  through parents, never through nodes outside U. A lone parent is trivially connected.
* Every decision is taken on the input graph, so candidate order cannot matter: a node added for
  one candidate is never a parent of, nor a path for, another. The extension is therefore one GES
  ring deep; new nodes are added in sorted GES order so ids are deterministic too.
* FF edge length is penalty * Euclidean distance between the parent's position and the new
  node's GES centre; the paper asks penalty > 1, we accept >= 1 (1 is the neutral ablation).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from agent.graph import GES, ExplorationGraph, ges_center
from agent.graph_kernels import PACK_BIAS as _BIAS
from agent.graph_kernels import candidate_cells, parent_sets_connected
from agent.registry import Registry, allow_in_scenarios, guarded

Undiscovered = Callable[[GES], bool]

#: 18-neighbourhood offsets: one or two non-zero coordinates (faces and edges, no corners).
NEIGHBOURS_18: tuple[GES, ...] = tuple(
    (di, dj, dk)
    for di, dj, dk in itertools.product((-1, 0, 1), repeat=3)
    if 1 <= abs(di) + abs(dj) + abs(dk) <= 2
)

_OFFSETS_18 = np.array(NEIGHBOURS_18, dtype=np.int64)


ExtensionFn = Callable[..., ExplorationGraph]
"""``fn(graph, **options) -> extended copy``; options are keywords (see ``extend``)."""


def _check_penalty(penalty: float) -> float:
    penalty = float(penalty)
    if not math.isfinite(penalty) or penalty < 1.0:
        raise ValueError(f"penalty (rho_FF) must be finite and >= 1, got {penalty}")
    return penalty


def pack_ges(cells: np.ndarray) -> np.ndarray:
    """(k, 3) GES indices -> int64 keys, order-preserving (lexicographic), for numpy set ops."""
    return ((cells[:, 0] + _BIAS) << 42) | ((cells[:, 1] + _BIAS) << 21) | (cells[:, 2] + _BIAS)


def ask_undiscovered(undiscovered: Undiscovered, cells: np.ndarray) -> np.ndarray:
    """Stage-1 verdict per row of `cells` (k, 3); one vectorized call if the predicate has one.

    A predicate may offer `undiscovered.many(cells) -> bool array` to skip one Python call per
    GES (thousands per allocation at 1000 nodes).
    """
    many = getattr(undiscovered, "many", None)
    if many is not None:
        return np.asarray(many(cells), dtype=bool).reshape(len(cells))
    return np.fromiter(
        (bool(undiscovered((i, j, k))) for i, j, k in cells.tolist()), dtype=bool, count=len(cells)
    )


def candidate_arrays(
    graph: ExplorationGraph, undiscovered: Undiscovered
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cells (c, 3) in sorted GES order, offsets (c + 1), parent F ids) of the candidates.

    Candidate i has the sorted F parents `parents[offsets[i]:offsets[i + 1]]`. All frontier x
    offset pairs at once (compiled), `undiscovered` asked once per distinct GES.
    """
    ges, fids = graph.frontier_arrays()
    none = (np.empty((0, 3), dtype=np.int64), np.zeros(1, dtype=np.int64), np.empty(0, np.int64))
    if not len(fids):
        return none
    cells, sizes, parent = candidate_cells(ges, fids, _OFFSETS_18)
    ok = ask_undiscovered(undiscovered, cells)
    if not ok.any():
        return none
    return cells[ok], np.r_[0, np.cumsum(sizes[ok])], parent[np.repeat(ok, sizes)]


def connected_parent_sets(
    graph: ExplorationGraph, offsets: np.ndarray, parents: np.ndarray
) -> np.ndarray:
    """Per candidate: is the subgraph induced by U = P_F | P_H connected?

    On the CSR export, compiled: U's nodes are stamped, and a search from one F parent
    through stamped nodes only must reach them all (each U is a handful of nodes).
    """
    ids, csr, _ = graph.to_csr()
    is_f = np.zeros(len(ids), dtype=bool)
    is_f[graph.rows_of(graph.frontier_arrays()[1])] = True
    return parent_sets_connected(
        np.ascontiguousarray(csr.indptr, dtype=np.int64),
        np.ascontiguousarray(csr.indices, dtype=np.int32), is_f,
        np.ascontiguousarray(offsets, dtype=np.int64), graph.rows_of(parents),
    )


def _std(graph: ExplorationGraph, **_: Any) -> ExplorationGraph:
    """Std: the graph as it is (a copy, so callers may edit the result freely)."""
    return graph.copy()


def _ext(
    graph: ExplorationGraph,
    *,
    undiscovered: Undiscovered,
    penalty: float,
    ges_size: float = 2.0,
    origin: npt.ArrayLike = (0.0, 0.0, 0.0),
    **_: Any,
) -> ExplorationGraph:
    """Ext (Algorithm 2): add a candidate only when its parent set U is connected on its own."""
    penalty = _check_penalty(penalty)
    cells, offsets, parents = candidate_arrays(graph, undiscovered)
    counts = np.diff(offsets)
    ok = counts == 1  # a lone F parent is adjacent to all of its H parents
    multi = np.flatnonzero(~ok)
    graph.to_csr()  # warm before the copy: the copy splices its export from this one
    coords = graph.coords()  # and extends these positions
    if len(multi):
        pick = np.flatnonzero(np.repeat(~ok, counts))
        sub = np.r_[0, np.cumsum(counts[multi])]
        ok[multi] = connected_parent_sets(graph, sub, parents[pick])
    out = graph.copy()
    if not ok.any():
        return out
    keep = np.repeat(ok, counts)
    cells, counts, parents = cells[ok], counts[ok], parents[keep]
    centres = ges_center(cells, ges_size, origin, top=None)  # the cube's: not clipped to the box
    rows = graph.rows_of(parents)
    child = np.repeat(np.arange(len(cells)), counts)
    lengths = penalty * np.linalg.norm(coords[rows] - centres[child], axis=1)
    out.add_linked_frontiers(cells, centres, counts, parents, lengths, extension=True)
    return out


def _window_ges(
    centre: np.ndarray, radius: float, ges_size: float, origin: np.ndarray
) -> list[GES]:
    """GES whose centres lie within `radius` of `centre`, in sorted order."""
    lo = np.floor((centre - radius - origin) / ges_size).astype(int)
    hi = np.floor((centre + radius - origin) / ges_size).astype(int)
    axes = [np.arange(lo[d], hi[d] + 1) for d in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    centres = ges_center(grid, ges_size, origin, top=None)
    inside = np.linalg.norm(centres - centre, axis=1) <= radius
    return [(int(a), int(b), int(c)) for a, b, c in grid[inside]]


def _nearest_node(coords: np.ndarray, point: np.ndarray) -> int:
    """Row of the node nearest to `point`; ties go to the lexicographically smallest position."""
    d = np.linalg.norm(coords - point, axis=1)
    ties = np.flatnonzero(d <= d.min())
    if len(ties) == 1:
        return int(ties[0])
    order = np.lexsort(coords[ties].T[::-1])
    return int(ties[order[0]])


def _uav_points(
    graph: ExplorationGraph, uav_positions: Mapping[int, npt.ArrayLike] | Iterable | None
) -> list[np.ndarray]:
    if uav_positions is None:
        return [graph.position(n) for n in graph.uavs().values()]
    if isinstance(uav_positions, Mapping):
        return [np.asarray(uav_positions[k], dtype=float) for k in sorted(uav_positions)]
    return [np.asarray(p, dtype=float) for p in uav_positions]


def _samp(
    graph: ExplorationGraph,
    *,
    undiscovered: Undiscovered,
    penalty: float,
    ges_size: float = 2.0,
    origin: npt.ArrayLike = (0.0, 0.0, 0.0),
    uav_positions: Mapping[int, npt.ArrayLike] | Iterable | None = None,
    rng: np.random.Generator | None = None,
    window: float | None = None,
    samples: int | None = None,
    **_: Any,
) -> ExplorationGraph:
    """Samp (Ding et al. 2025 as the paper describes it): sensing-window sampling, no topology.

    Per UAV position (by UAV id when given as a mapping or taken from the M nodes), the pool is
    the undiscovered GES with centre within `window` metres that have no graph node and were not
    sampled by an earlier window; `samples` of them are drawn uniformly without replacement.
    Each drawn GES gets an F node at its centre and one edge to its Euclidean-nearest node of the
    input graph (any kind), of length penalty * distance.
    """
    penalty = _check_penalty(penalty)
    if rng is None:
        raise ValueError("samp needs a numpy.random.Generator (rng=...) for reproducibility")
    if window is None or samples is None:
        raise ValueError("samp needs window=... and samples=... (agent.samp_window, "
                         "agent.samp_samples)")
    if samples < 0:
        raise ValueError(f"samples must be >= 0, got {samples}")
    if len(graph) == 0:
        return graph.copy()
    org = np.asarray(origin, dtype=float)
    coords = graph.coords()
    ids, _csr, _index = graph.to_csr()  # warm before the copy: the copy splices its export from it
    out = graph.copy()
    taken: dict[GES, None] = {}  # drawn GES, in drawing order
    for point in _uav_points(graph, uav_positions):
        window_ges = [g for g in _window_ges(point, window, ges_size, org) if g not in taken]
        window_ges = [g for g in window_ges if graph.frontier_of(g) is None]
        if not window_ges:
            continue
        ask = ask_undiscovered(undiscovered, np.array(window_ges, dtype=np.int64).reshape(-1, 3))
        pool = [g for g, free in zip(window_ges, ask.tolist(), strict=True) if free]
        if not pool or samples == 0:
            continue
        picks = rng.choice(len(pool), size=min(samples, len(pool)), replace=False)
        taken.update((pool[i], None) for i in sorted(int(p) for p in picks))
    if not taken:
        return out
    cells = np.array(list(taken), dtype=np.int64)
    centres = ges_center(cells, ges_size, org, top=None)
    rows = np.array([_nearest_node(coords, c) for c in centres], dtype=np.int64)
    lengths = [  # 1-D norms, as one edge at a time gave
        penalty * _length(coords[r] - c) for r, c in zip(rows, centres, strict=True)
    ]
    ones = np.ones(len(cells), dtype=np.int64)
    out.add_linked_frontiers(cells, centres, ones, ids[rows], lengths, extension=True)
    return out


EXTENSIONS: Registry[ExtensionFn] = Registry("extension")
EXTENSIONS.register("std", _std)
EXTENSIONS.register("ext", _ext)
EXTENSIONS.register("samp", _samp)


def register_extension(name: str, fn: ExtensionFn, *, replace: bool = False,
                       label: str | None = None) -> ExtensionFn:
    """Make `extend(graph, name, ...)` call `fn(graph, **options)` (and allow ``agent.ext``).

    `fn` receives the UAV's graph and the keyword options of `extend` (`undiscovered`,
    `penalty`, `ges_size`, `uav_positions`, `rng`, `origin`, `window`, `samples`; accept
    `**_` for those it ignores) and returns a new `ExplorationGraph` (`graph.copy()` and add
    to it): it must not edit `graph`, and must be deterministic given `graph` and `rng`.
    `label` names it in tables and plots.
    """
    EXTENSIONS.register(name, guarded(f"extension {name!r}", fn), replace=replace, label=label)
    allow_in_scenarios("agent.ext", name)
    return fn


def extend(
    graph: ExplorationGraph,
    mode: str,
    *,
    undiscovered: Undiscovered,
    penalty: float,
    ges_size: float = 2.0,
    uav_positions: Mapping[int, npt.ArrayLike] | Iterable | None = None,
    rng: np.random.Generator | None = None,
    origin: npt.ArrayLike = (0.0, 0.0, 0.0),
    window: float | None = None,
    samples: int | None = None,
) -> ExplorationGraph:
    """Return the extended graph G_ext of `graph` for mode std | ext | samp (or a registered one).

    `undiscovered(ges)` tells whether a GES is in stage 1. `rng`, `window` and `samples` are
    used by `samp` only, which needs all three (the scenario's agent.samp_window and
    agent.samp_samples: the core has no value of its own that could differ from the run's).
    """
    fn = EXTENSIONS[mode]
    return fn(
        graph,
        undiscovered=undiscovered,
        penalty=penalty,
        ges_size=ges_size,
        uav_positions=uav_positions,
        rng=rng,
        origin=origin,
        window=window,
        samples=samples,
    )


def _length(v: np.ndarray) -> float:
    """Euclidean length summed left to right, as ``swarm.vecmath.norm`` (the allocation core
    imports no other package): not through BLAS, whose last bit depends on the CPU."""
    x, y, z = v.tolist()
    return math.sqrt(x * x + y * y + z * z)
