"""tau benchmark: wall time of one full allocation (extension + distances + partition +
assignment) on generated exploration-like graphs, for every ext x method x metric combination.

Graphs: a street grid of 1-GES-wide corridors (a random spanning tree of the grid plus ~15 %
extra streets, so a few loops), H nodes every 2 GES along kept streets, F leaves in the GES
beside the corridor hanging from one or two H nodes, the UAVs' M nodes on random H nodes, all on
one GES layer (quasi-planar). Every GES off the corridors without a node is undiscovered, so Ext
and Samp have candidates everywhere along the graph's rim. "nodes" is the size of the graph
before extension; Ext adds about 60 % more nodes to these graphs, Samp a few per UAV.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence

import numpy as np

from agent.extension import extend, pack_ges
from agent.graph import GES, ExplorationGraph, ges_center
from agent.partition import allocate

GES_SIZE = 2.0
PENALTY = 1.5
EXTS = ("std", "ext", "samp")
METHOD_NAMES = ("voronoi", "kmedoids")
METRIC_NAMES = ("geodesic", "euclidean")
_STEP = 2  # H spacing along a street, in GES
_BLOCK = 4  # street spacing, in GES
_NODES_PER_INTERSECTION = 7.2  # measured average, used to size the grid


def _spanning_streets(gx: int, gy: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """Grid edges between intersections: random spanning tree + ~15 % extra (loops)."""

    def nid(a: int, b: int) -> int:
        return a * gy + b

    edges = [(nid(a, b), nid(a + 1, b)) for a in range(gx - 1) for b in range(gy)]
    edges += [(nid(a, b), nid(a, b + 1)) for a in range(gx) for b in range(gy - 1)]
    order = rng.permutation(len(edges))
    parent = list(range(gx * gy))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    kept, spare = [], []
    for e in order:
        a, b = edges[int(e)]
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
            kept.append((a, b))
        else:
            spare.append((a, b))
    extra = int(0.15 * len(spare))
    return kept + spare[:extra]


def make_exploration_graph(
    n_nodes: int, n_uavs: int, rng: np.random.Generator
) -> tuple[ExplorationGraph, Callable[[GES], bool]]:
    """An exploration-like graph of about `n_nodes` nodes and its `undiscovered` predicate."""
    side = max(2, int(round(np.sqrt(n_nodes / _NODES_PER_INTERSECTION))) + 1)
    g = ExplorationGraph()
    h_at: dict[GES, int] = {}
    corridor: set[GES] = set()

    def history(ges: GES) -> int:
        if ges not in h_at:
            h_at[ges] = g.add_history(ges_center(ges, GES_SIZE))
        return h_at[ges]

    for a, b in _spanning_streets(side, side, rng):
        (ia, ja), (ib, jb) = divmod(a, side), divmod(b, side)
        p0 = np.array([ia * _BLOCK, ja * _BLOCK])
        p1 = np.array([ib * _BLOCK, jb * _BLOCK])
        cells = [tuple(p0 + (p1 - p0) * t // _BLOCK) for t in range(_BLOCK + 1)]
        corridor.update((int(i), int(j), 0) for i, j in cells)
        hs = [history((int(i), int(j), 0)) for i, j in cells[::_STEP]]
        for u, v in zip(hs, hs[1:], strict=False):
            d = float(np.linalg.norm(g.position(u) - g.position(v)))
            g.add_edge(u, v, d * (1.0 + 0.1 * rng.random()))
    hist = sorted(h_at.items())
    for ges, h in hist:
        for off in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1)):
            cell = (ges[0] + off[0], ges[1] + off[1], 0)
            if cell in corridor or g.frontier_of(cell) is not None or rng.random() > 0.45:
                continue
            f = g.add_frontier(cell, ges_center(cell, GES_SIZE))
            g.add_edge(f, h, float(np.linalg.norm(g.position(f) - g.position(h))) * 1.1)
            other = (ges[0] + 2 * off[0], ges[1] + 2 * off[1], 0)
            if other in h_at and rng.random() < 0.5:
                h2 = h_at[other]
                g.add_edge(f, h2, float(np.linalg.norm(g.position(f) - g.position(h2))) * 1.1)
    for uav, i in enumerate(rng.choice(len(hist), size=n_uavs, replace=False)):
        ges, h = hist[int(i)]
        m = g.add_uav(uav, ges_center(ges, GES_SIZE) + np.array([0.3, 0.2, 0.0]))
        g.add_edge(m, h, float(np.linalg.norm(g.position(m) - g.position(h))))

    return g, _Undiscovered(corridor | set(g.frontier_ges()))


class _Undiscovered:
    """Stage-1 predicate of the generated world: layer k = 0 minus the known GES.

    Offers the vectorized `many` an agent's GES grid can offer too (see extension.py).
    """

    def __init__(self, known: set[GES]) -> None:
        self.known = known
        self._packed = np.sort(pack_ges(np.array(sorted(known), dtype=np.int64).reshape(-1, 3)))

    def __call__(self, ges: GES) -> bool:
        return ges[2] == 0 and tuple(ges) not in self.known

    def many(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        keys = pack_ges(cells)
        at = np.minimum(np.searchsorted(self._packed, keys), max(len(self._packed) - 1, 0))
        known = self._packed[at] == keys if len(self._packed) else np.zeros(len(keys), bool)
        return (cells[:, 2] == 0) & ~known


def time_allocation(
    graph: ExplorationGraph,
    undiscovered: Callable[[GES], bool],
    ext: str,
    method: str,
    metric: str,
    repeats: int,
    seed: int = 0,
) -> list[float]:
    """Milliseconds of `repeats` full allocations on a fresh copy each time (cold CSR cache)."""
    out = []
    for r in range(repeats):
        base = graph.copy()
        for m in base.uavs().values():  # as after a tick's UpdateGraph: the CSR export is cold
            for nbr, length in list(base.iter_neighbors(m)):
                base.add_edge(m, nbr, length)
        rng = np.random.default_rng(seed + r)
        t0 = time.perf_counter()
        g_ext = extend(
            base, ext, undiscovered=undiscovered, penalty=PENALTY, ges_size=GES_SIZE, rng=rng
        )
        allocate(g_ext, method, metric, rng=rng)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def tau_bench(
    json_out: bool = False,
    sizes: Sequence[int] = (300, 1000, 3000, 10000),
    uavs: Sequence[int] = (3, 10),
    repeats: int | None = None,
) -> None:
    """Print median / p90 ms per (nodes, uavs, ext, method, metric); JSON only if `json_out`."""
    results = []
    for size in sizes:
        reps = (
            repeats if repeats is not None else (25 if size <= 1000 else 9 if size <= 3000 else 3)
        )
        for n_uav in uavs:
            graph, undiscovered = make_exploration_graph(size, n_uav, np.random.default_rng(size))
            for ext in EXTS:
                for method in METHOD_NAMES:
                    for metric in METRIC_NAMES:
                        ms = time_allocation(graph, undiscovered, ext, method, metric, reps)
                        results.append(
                            {
                                "nodes": len(graph),
                                "uavs": n_uav,
                                "ext": ext,
                                "method": method,
                                "metric": metric,
                                "median_ms": round(float(np.median(ms)), 3),
                                "p90_ms": round(float(np.percentile(ms, 90)), 3),
                            }
                        )
    if json_out:
        print(json.dumps({"results": results}))
        return
    cols = ("nodes", "uavs", "ext", "method", "metric", "median_ms", "p90_ms")
    print("{:>6} {:>4} {:<5} {:<9} {:<10} {:>10} {:>9}".format(*cols))
    for r in results:
        print(
            f"{r['nodes']:>6} {r['uavs']:>4} {r['ext']:<5} {r['method']:<9} {r['metric']:<10} "
            f"{r['median_ms']:>10.2f} {r['p90_ms']:>9.2f}"
        )


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--sizes", type=int, nargs="+", default=[300, 1000, 3000, 10000])
    parser.add_argument("--uavs", type=int, nargs="+", default=[3, 10])
    parser.add_argument("--repeats", type=int, default=None)
    args = parser.parse_args(argv)
    tau_bench(args.json, tuple(args.sizes), tuple(args.uavs), args.repeats)


if __name__ == "__main__":
    main()
