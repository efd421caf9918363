"""Exploration graph of one UAV (paper III-A): F, H and M nodes with undirected weighted edges.

Storage is a dict of dicts (cheap local edits while the map grows); the scipy CSR export used by
every shortest-path computation is built on demand and cached until the topology changes, so a
burst of allocations on an unchanged graph pays for the export once.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import ItemsView, Iterable, Iterator, Sequence
from typing import SupportsInt

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix

GES = tuple[int, int, int]
_instances = itertools.count()


def _as_position(pos: npt.ArrayLike) -> tuple[float, float, float]:
    arr = np.asarray(pos, dtype=float).reshape(-1)
    if arr.shape == (3,):
        x, y, z = arr.tolist()  # math.isfinite on three floats: no array reduction per node
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            return (x, y, z)
    raise ValueError(f"position must be 3 finite numbers, got {pos!r}")


def as_ges(ges: Iterable[SupportsInt]) -> GES:
    if isinstance(ges, np.ndarray) and ges.ndim == 1 and ges.dtype.kind in "iu":  # a batch row
        t = tuple(ges.tolist())
    else:
        t = tuple(int(c) for c in ges)
    if len(t) != 3:
        raise ValueError(f"GES index must be (i, j, k), got {ges!r}")
    return (t[0], t[1], t[2])


def _lookup(ids: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Rows of `nodes` in the id array `ids` (all present)."""
    lut = np.zeros(int(ids.max()) + 1 if len(ids) else 0, dtype=np.int64)
    lut[ids] = np.arange(len(ids))
    return lut[nodes]


def ges_of_position(
    pos: npt.ArrayLike, ges_size: float, origin: npt.ArrayLike = (0.0, 0.0, 0.0)
) -> GES:
    """GES (i, j, k) containing `pos`: cell i spans [i, i+1) * ges_size from the origin."""
    p = (np.asarray(pos, dtype=float) - np.asarray(origin, dtype=float)) / ges_size
    f = np.floor(p).astype(int)
    return (int(f[0]), int(f[1]), int(f[2]))


def ges_center(
    ges: Iterable[int] | np.ndarray,
    ges_size: float,
    origin: npt.ArrayLike = (0.0, 0.0, 0.0),
    top: npt.ArrayLike | None = None,
) -> np.ndarray:
    """Centre of a GES, or of each row of a (k, 3) array of them: the position the paper gives
    to a GES node. The one definition every module uses.

    With ``top``, the far corner of the exploration box (the map's voxel grid), it is the centre
    of the part of the GES inside the box: a GES the box clips (the top layer of a 3.2 m world)
    keeps its node inside the box. Without, it is the centre of the whole cube.
    """
    g = np.asarray(ges if isinstance(ges, np.ndarray) else tuple(ges), dtype=float)
    org = np.asarray(origin, dtype=float)
    if top is None:
        return org + (g + 0.5) * ges_size
    lo = org + g * ges_size
    return (lo + np.minimum(lo + ges_size, np.asarray(top, dtype=float))) / 2.0


class ExplorationGraph:
    """Undirected graph of Frontier (F), History (H) and UAV (M) nodes.

    M nodes are mobile H nodes (paper III-A): they keep a UAV id and may move with
    `set_position`. Edge kinds are not policed here: the paper's base graph holds HH and HF
    edges only, extensions add FF edges, and both are the same structure.
    """

    def __init__(self) -> None:
        self._kind: dict[int, str] = {}
        self._pos: dict[int, tuple[float, float, float]] = {}
        self._adj: dict[int, dict[int, float]] = {}
        # Nodes whose neighbour dict is this graph's own; None: all are. `copy` shares the
        # dicts (copy-on-write): an edit first copies a dict not in the set (`_own`).
        self._owned: set[int] | None = None
        self._ges_to_id: dict[GES, int] = {}
        self._id_to_ges: dict[int, GES] = {}
        self._uav_to_id: dict[int, int] = {}
        self._id_to_uav: dict[int, int] = {}
        self._extension: set[int] = set()
        self._next_id = 0
        self._uid = next(_instances)
        self._version = 0
        self._csr: tuple[np.ndarray, csr_matrix, dict[int, int]] | None = None
        self._coords: np.ndarray | None = None
        self._index: dict[int, int] | None = None
        self._lut: np.ndarray | None = None

    # ----------------------------------------------------------------- construction
    def _new_node(self, kind: str, pos: npt.ArrayLike, node_id: int | None) -> int:
        if node_id is None:
            node_id = self._next_id
        node_id = int(node_id)
        if node_id in self._kind:
            raise ValueError(f"node {node_id} already exists")
        p = _as_position(pos)
        self._kind[node_id] = kind
        self._pos[node_id] = p
        self._adj[node_id] = {}
        if self._owned is not None:
            self._owned.add(node_id)
        self._next_id = max(self._next_id, node_id + 1)
        self._touch(topology=True)
        return node_id

    def add_history(self, pos: npt.ArrayLike, *, node_id: int | None = None) -> int:
        """Add an H node (a free-space waypoint some UAV reached) and return its id."""
        return self._new_node("H", pos, node_id)

    def add_frontier(
        self,
        ges: Iterable[int],
        pos: npt.ArrayLike,
        *,
        node_id: int | None = None,
        extension: bool = False,
    ) -> int:
        """Add the F node of GES `ges`; one F node per GES.

        `extension=True` marks a node added by a graph extension (an undiscovered GES rather
        than a sensed frontier), so planners can tell the two apart.
        """
        key = as_ges(ges)
        if key in self._ges_to_id:
            raise ValueError(f"GES {key} already has node {self._ges_to_id[key]}")
        nid = self._new_node("F", pos, node_id)
        self._ges_to_id[key] = nid
        self._id_to_ges[nid] = key
        if extension:
            self._extension.add(nid)
        return nid

    def add_frontiers(
        self,
        ges: Sequence[GES] | np.ndarray,
        positions: npt.ArrayLike,
        *,
        extension: bool = False,
    ) -> list[int]:
        """Add many F nodes at once (extensions add hundreds per allocation); returns ids.

        `ges` may be a (k, 3) integer array, which skips the per-key conversion.
        """
        pos = np.asarray(positions, dtype=float).reshape(len(ges), 3)
        if not np.all(np.isfinite(pos)):
            raise ValueError("positions must be finite")
        if isinstance(ges, np.ndarray) and ges.dtype.kind in "iu" and ges.shape[1:] == (3,):
            keys: list[GES] = list(map(tuple, ges.tolist()))  # already ints: skip the checks
        else:
            keys = [as_ges(g) for g in ges]
        if len(set(keys)) != len(keys) or any(k in self._ges_to_id for k in keys):
            raise ValueError("a GES is given twice or already has a node")
        first = self._next_id
        ids = list(range(first, first + len(keys)))
        # bulk dict updates (same insertion order as one node at a time, no Python loop)
        self._kind.update(dict.fromkeys(ids, "F"))
        self._pos.update(zip(ids, map(tuple, pos.tolist()), strict=True))
        self._adj.update(zip(ids, ({} for _ in ids), strict=True))
        self._ges_to_id.update(zip(keys, ids, strict=True))
        self._id_to_ges.update(zip(ids, keys, strict=True))
        if self._owned is not None:
            self._owned.update(ids)
        if extension:
            self._extension.update(ids)
        self._next_id = first + len(keys)
        self._touch(topology=True)
        return ids

    def add_edges(self, edges: Iterable[tuple[int, int, float]]) -> None:
        """Add or overwrite many edges; same rules as `add_edge`."""
        edges = list(edges)
        lengths = np.array([e[2] for e in edges], dtype=float)
        if not np.all(np.isfinite(lengths) & (lengths >= 0.0)):
            raise ValueError("edge lengths must be finite and >= 0")
        adj = self._adj
        for a, b, _ in edges:
            if a == b or a not in adj or b not in adj:
                raise ValueError(f"edge {a}-{b}: self-loop or unknown node")
        self._own(itertools.chain.from_iterable((a, b) for a, b, _ in edges))
        for (a, b, _), w in zip(edges, lengths.tolist(), strict=True):
            adj[a][b] = w
            adj[b][a] = w
        self._touch(topology=True, coords=False)

    def add_linked_frontiers(
        self,
        ges: Sequence[GES] | np.ndarray,
        positions: npt.ArrayLike,
        counts: npt.ArrayLike,
        parents: npt.ArrayLike,
        lengths: npt.ArrayLike,
        *,
        extension: bool = False,
    ) -> list[int]:
        """Add F nodes, node i linked to the next `counts[i]` ids of `parents` (existing nodes).

        Same result as `add_frontiers` then `add_edges` (ids, neighbour order), for the bulk
        adds of an extension: when the CSR export was cached, the new export is spliced from
        it with numpy instead of being rebuilt from the dicts at the next `to_csr`.
        """
        counts = np.asarray(counts, dtype=np.int64).reshape(-1)
        par = np.asarray(parents, dtype=np.int64).reshape(-1)
        w = np.asarray(lengths, dtype=float).reshape(-1)
        if len(counts) != len(ges) or counts.sum() != len(par) or len(w) != len(par):
            raise ValueError("counts, parents and lengths do not match")
        if not np.all(np.isfinite(w) & (w >= 0.0)):
            raise ValueError("edge lengths must be finite and >= 0")
        adj = self._adj
        if not all(map(adj.__contains__, par.tolist())):
            raise ValueError("parents must be existing nodes")
        child = np.repeat(np.arange(len(counts)), counts)
        if len(np.unique(child * (int(par.max()) + 1 if len(par) else 1) + par)) != len(par):
            raise ValueError("a parent is given twice for one node")
        old_csr, old_coords, old_index = self._csr, self._coords, self._index
        ids = self.add_frontiers(ges, positions, extension=extension)
        self._lut = None
        new = np.asarray(ids, dtype=np.int64)[child]
        self._own(par.tolist())
        for a, b, x in zip(new.tolist(), par.tolist(), w.tolist(), strict=True):
            adj[a][b] = x
            adj[b][a] = x
        if old_csr is not None and old_index is not None:
            self._splice_csr(old_csr, old_index, ids, child, par, w)
        if old_coords is not None and self._csr is not None:
            pos = np.asarray(positions, dtype=float).reshape(len(ids), 3)
            coords = np.concatenate([old_coords, pos])
            coords.setflags(write=False)
            self._coords = coords
        return ids

    def _splice_csr(
        self,
        old: tuple[np.ndarray, csr_matrix, dict[int, int]],
        old_index: dict[int, int],
        ids: list[int],
        child: np.ndarray,
        par: np.ndarray,
        w: np.ndarray,
    ) -> None:
        """CSR of the graph after `add_linked_frontiers`, from the export before it.

        New nodes take the next rows; every row keeps its old entries and gets the new ones
        appended in edge order, exactly the dict order `to_csr` would export.
        """
        old_ids, mat, _ = old
        n, k = len(old_ids), len(ids)
        index = dict(old_index)
        index.update(zip(ids, range(n, n + k), strict=True))
        prow = _lookup(old[0], par)
        crow = n + child
        deg = np.diff(mat.indptr)
        rows = np.concatenate([np.repeat(np.arange(n), deg), prow, crow])
        cols = np.concatenate([mat.indices, crow, prow])
        data = np.concatenate([mat.data, w, w])
        order = np.argsort(rows, kind="stable")
        indptr = np.zeros(n + k + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n + k), out=indptr[1:])
        matrix = csr_matrix(
            (data[order], cols[order].astype(mat.indices.dtype), indptr), shape=(n + k, n + k)
        )
        all_ids = np.concatenate([old_ids, np.asarray(ids, dtype=np.int64)])
        self._csr = (all_ids, matrix, index)
        self._index = index

    def add_uav(self, uav: int, pos: npt.ArrayLike, *, node_id: int | None = None) -> int:
        """Add the M node of UAV `uav`; one M node per UAV."""
        uav = int(uav)
        if uav in self._uav_to_id:
            raise ValueError(f"UAV {uav} already has node {self._uav_to_id[uav]}")
        nid = self._new_node("M", pos, node_id)
        self._uav_to_id[uav] = nid
        self._id_to_uav[nid] = uav
        return nid

    def add_edge(self, a: int, b: int, length: float) -> None:
        """Add or overwrite the undirected edge a-b; lengths are finite and >= 0."""
        if a == b:
            raise ValueError(f"self-loop on node {a}")
        if a not in self._kind or b not in self._kind:
            raise KeyError(f"edge {a}-{b}: unknown node")
        length = float(length)
        if not math.isfinite(length) or length < 0.0:
            raise ValueError(f"edge {a}-{b}: length must be finite and >= 0, got {length}")
        self._own((a, b))
        self._adj[a][b] = length
        self._adj[b][a] = length
        self._touch(topology=True, coords=False)

    def remove_edge(self, a: int, b: int) -> None:
        """Remove the edge a-b (KeyError if absent)."""
        self._own((a, b))
        del self._adj[a][b]
        del self._adj[b][a]
        self._touch(topology=True, coords=False)

    def remove_node(self, node: int) -> None:
        """Remove a node, its edges and its GES / UAV bookkeeping."""
        nbrs = self._adj.pop(node)
        if self._owned is not None:
            self._owned.discard(node)
        self._own(nbrs)
        for other in nbrs:
            del self._adj[other][node]
        del self._kind[node]
        del self._pos[node]
        ges = self._id_to_ges.pop(node, None)
        if ges is not None:
            del self._ges_to_id[ges]
        uav = self._id_to_uav.pop(node, None)
        if uav is not None:
            del self._uav_to_id[uav]
        self._extension.discard(node)
        self._touch(topology=True)

    def _own(self, nodes: Iterable[int]) -> None:
        """Make the neighbour dicts of `nodes` this graph's own before editing them."""
        owned = self._owned
        if owned is None:
            return
        adj = self._adj
        fresh = set(nodes).difference(owned)
        # copies under the same keys: each keeps its place in the dict
        adj.update(zip(fresh, map(dict, map(adj.__getitem__, fresh)), strict=True))
        owned.update(fresh)

    def set_position(self, node: int, pos: npt.ArrayLike) -> None:
        """Move a node (UAV nodes move every tick); edge lengths are the caller's business."""
        if node not in self._pos:
            raise KeyError(node)
        self._pos[node] = _as_position(pos)
        self._touch(topology=False)

    def _touch(self, *, topology: bool, coords: bool = True) -> None:
        self._version += 1
        if topology:
            self._csr = None
            self._index = None
            self._lut = None
        if coords:
            self._coords = None

    # ----------------------------------------------------------------- queries
    def kind(self, node: int) -> str:
        return self._kind[node]

    def position(self, node: int) -> np.ndarray:
        return np.array(self._pos[node], dtype=float)

    def has_node(self, node: int) -> bool:
        return node in self._kind

    def nodes(self) -> list[int]:
        """Node ids in insertion order."""
        return list(self._kind)

    def nodes_of_kind(self, kind: str) -> list[int]:
        return [n for n, k in self._kind.items() if k == kind]

    def edges(self) -> list[tuple[int, int, float]]:
        """Each undirected edge once, as (a, b, length) with a < b."""
        return [(a, b, w) for a, nbrs in self._adj.items() for b, w in nbrs.items() if a < b]

    def edge_count(self) -> int:
        """``len(edges())`` without listing them (no self-loops: each edge is in two dicts)."""
        return sum(map(len, self._adj.values())) // 2

    def neighbors(self, node: int) -> dict[int, float]:
        """Copy of the neighbour -> edge length map of `node`."""
        return dict(self._adj[node])

    def iter_neighbors(self, node: int) -> ItemsView[int, float]:
        """Read-only (neighbour, length) view, without the copy `neighbors` makes."""
        return self._adj[node].items()

    def degree(self, node: int) -> int:
        return len(self._adj[node])

    def reachable(self, node: int) -> set[int]:
        """The nodes connected to `node` (itself included)."""
        adj, seen, todo = self._adj, {node}, [node]
        while todo:
            for nbr in adj[todo.pop()]:
                if nbr not in seen:
                    seen.add(nbr)
                    todo.append(nbr)
        return seen

    def has_edge(self, a: int, b: int) -> bool:
        return a in self._adj and b in self._adj[a]

    def edge_length(self, a: int, b: int) -> float:
        return self._adj[a][b]

    def frontier_of(self, ges: Iterable[int]) -> int | None:
        try:
            found = self._ges_to_id.get(ges)  # type: ignore[call-overload]
        except TypeError:  # unhashable, e.g. a list or an array
            found = None
        return found if found is not None else self._ges_to_id.get(as_ges(ges))

    def ges_of(self, node: int) -> GES | None:
        return self._id_to_ges.get(node)

    def frontier_ges(self) -> dict[GES, int]:
        """Copy of the GES -> F node map."""
        return dict(self._ges_to_id)

    def frontier_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(GES (k, 3) int64, F node ids (k,)) in `frontier_ges()` order, without the dict
        copy and the per-tuple array conversion."""
        k = len(self._ges_to_id)
        ges = np.fromiter(itertools.chain.from_iterable(self._ges_to_id), dtype=np.int64,
                          count=3 * k).reshape(k, 3)
        return ges, np.fromiter(self._ges_to_id.values(), dtype=np.int64, count=k)

    def uav_node(self, uav: int) -> int | None:
        return self._uav_to_id.get(int(uav))

    def uav_of(self, node: int) -> int | None:
        return self._id_to_uav.get(node)

    def uavs(self) -> dict[int, int]:
        """UAV id -> M node id, sorted by UAV id."""
        return dict(sorted(self._uav_to_id.items()))

    def is_extension(self, node: int) -> bool:
        return node in self._extension

    def revision(self) -> tuple[int, int]:
        """(instance, version): equal only for the same graph object in the same state."""
        return (self._uid, self._version)

    def __len__(self) -> int:
        return len(self._kind)

    def __contains__(self, node: object) -> bool:
        return node in self._kind

    def __iter__(self) -> Iterator[int]:
        return iter(list(self._kind))

    def copy(self) -> ExplorationGraph:
        """Independent copy (same ids); the CSR cache is shared until either side changes,
        the neighbour dicts until either side edits them (copy-on-write, `_own`)."""
        g = ExplorationGraph.__new__(ExplorationGraph)
        g._kind = dict(self._kind)
        g._pos = dict(self._pos)
        g._adj = dict(self._adj)
        self._owned = set()
        g._owned = set()
        g._ges_to_id = dict(self._ges_to_id)
        g._id_to_ges = dict(self._id_to_ges)
        g._uav_to_id = dict(self._uav_to_id)
        g._id_to_uav = dict(self._id_to_uav)
        g._extension = set(self._extension)
        g._next_id = self._next_id
        g._uid = next(_instances)
        g._version = 0
        g._csr = self._csr
        g._coords = self._coords
        g._index = self._index
        g._lut = self._lut
        return g

    # ----------------------------------------------------------------- exports
    def to_csr(self) -> tuple[np.ndarray, csr_matrix, dict[int, int]]:
        """(ids, symmetric CSR matrix of edge lengths, id -> row), cached until edited.

        Rows follow insertion order. Zero-length edges are stored as explicit zeros, which
        scipy.sparse.csgraph treats as edges. Treat the returned objects as read-only.
        """
        if self._csr is None:
            ids = np.fromiter(self._kind, dtype=np.int64, count=len(self._kind))
            index = self.row_index()
            n = len(ids)
            nbrs = self._adj.values()
            counts = np.fromiter(map(len, nbrs), dtype=np.int64, count=n)
            indptr = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(counts, out=indptr[1:])
            total = int(indptr[-1])
            raw = np.fromiter(itertools.chain.from_iterable(nbrs), dtype=np.int64, count=total)
            data = np.fromiter(
                itertools.chain.from_iterable(d.values() for d in nbrs), dtype=float, count=total
            )
            lut = np.zeros(int(ids.max()) + 1 if n else 0, dtype=np.int32)
            lut[ids] = np.arange(n, dtype=np.int32)
            cols = lut[raw]
            matrix = csr_matrix((data, cols, indptr), shape=(n, n))
            self._csr = (ids, matrix, index)
        return self._csr

    def rows_of(self, nodes: npt.ArrayLike) -> np.ndarray:
        """Rows of `to_csr()` of many node ids at once (no per-id dict lookups)."""
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        if len(nodes) and not all(n in self._kind for n in (int(nodes.min()), int(nodes.max()))):
            raise KeyError("unknown node id")
        ids = self.to_csr()[0]
        if self._lut is None:
            lut = np.full(int(ids.max()) + 1 if len(ids) else 0, -1, dtype=np.int64)
            lut[ids] = np.arange(len(ids))
            self._lut = lut
        rows = self._lut[nodes]
        if (rows < 0).any():
            raise KeyError("unknown node id")
        return rows

    def row_index(self) -> dict[int, int]:
        """Node id -> row of `to_csr()` / `coords()` (insertion order); cached, read-only."""
        if self._index is None:
            self._index = {n: i for i, n in enumerate(self._kind)}
        return self._index

    def coords(self) -> np.ndarray:
        """(n, 3) node positions, rows aligned with `to_csr()` ids; cached, read-only."""
        if self._coords is None:
            n = len(self._pos)
            arr = np.fromiter(itertools.chain.from_iterable(self._pos.values()), dtype=float,
                              count=3 * n).reshape(n, 3)
            arr.setflags(write=False)
            self._coords = arr
        return self._coords
