"""ExplorationGraph: bookkeeping, edges, copies and the cached CSR export."""

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from agent.graph import ExplorationGraph, ges_center, ges_of_position


def small() -> tuple[ExplorationGraph, int, int, int, int]:
    g = ExplorationGraph()
    h1 = g.add_history((1.0, 1.0, 1.0))
    h2 = g.add_history((5.0, 1.0, 1.0))
    f = g.add_frontier((3, 1, 0), ges_center((3, 1, 0), 2.0))
    m = g.add_uav(7, (1.5, 1.0, 1.0))
    g.add_edge(h1, h2, 4.0)
    g.add_edge(h2, f, 2.5)
    g.add_edge(m, h1, 0.5)
    return g, h1, h2, f, m


def test_kinds_positions_and_lookups() -> None:
    g, h1, h2, f, m = small()
    assert [g.kind(n) for n in (h1, h2, f, m)] == ["H", "H", "F", "M"]
    assert np.allclose(g.position(f), (7.0, 3.0, 1.0))
    assert g.frontier_of((3, 1, 0)) == f and g.frontier_of((0, 0, 0)) is None
    assert g.ges_of(f) == (3, 1, 0) and g.ges_of(h1) is None
    assert g.uav_node(7) == m and g.uav_of(m) == 7 and g.uav_of(h1) is None
    assert len(g) == 4 and g.has_node(f) and not g.has_node(99)
    assert g.neighbors(h2) == {h1: 4.0, f: 2.5}


def test_edges_listed_once_and_removal_cleans_up() -> None:
    g, h1, h2, f, m = small()
    assert sorted(g.edges()) == sorted([(h1, h2, 4.0), (h2, f, 2.5), (h1, m, 0.5)])
    assert g.edge_count() == 3
    g.remove_edge(h2, h1)
    assert not g.has_edge(h1, h2) and g.edge_count() == 2
    g.remove_node(f)
    assert g.frontier_of((3, 1, 0)) is None and g.neighbors(h2) == {}
    g.remove_node(m)
    assert g.uav_node(7) is None and g.edge_count() == len(g.edges()) == 0
    g.add_frontier((3, 1, 0), (7.0, 3.0, 1.0))  # the GES is free again
    with pytest.raises(ValueError):
        g.add_frontier((3, 1, 0), (7.0, 3.0, 1.0))


def test_reachable_is_the_connected_component() -> None:
    g, h1, h2, f, m = small()
    assert g.reachable(m) == {m, h1, h2, f}
    island = g.add_history((9.0, 1.0, 1.0))
    far = g.add_frontier((5, 0, 0), ges_center((5, 0, 0), 2.0))
    g.add_edge(island, far, 1.0)
    assert g.reachable(m) == {m, h1, h2, f} and g.reachable(far) == {island, far}
    g.add_edge(h2, island, 4.0)
    assert g.reachable(m) == {m, h1, h2, f, island, far}


def test_invalid_input_rejected() -> None:
    g, h1, h2, f, m = small()
    with pytest.raises(ValueError):
        g.add_edge(h1, h1, 1.0)
    with pytest.raises(ValueError):
        g.add_edge(h1, f, -1.0)
    with pytest.raises(KeyError):
        g.add_edge(h1, 1234, 1.0)
    with pytest.raises(ValueError):
        g.add_uav(7, (0, 0, 0))
    with pytest.raises(ValueError):
        g.add_history((0.0, np.nan, 0.0))


def test_csr_matches_edges_and_cache_follows_changes() -> None:
    g, h1, h2, f, m = small()
    ids, mat, index = g.to_csr()
    assert list(ids) == g.nodes() and g.to_csr()[1] is mat
    d = dijkstra(mat, indices=index[m])
    assert d[index[f]] == pytest.approx(0.5 + 4.0 + 2.5)
    g.set_position(m, (2.0, 1.0, 1.0))
    assert g.to_csr()[1] is mat  # moving a node keeps the topology cache
    assert np.allclose(g.coords()[index[m]], (2.0, 1.0, 1.0))
    g.add_edge(h1, f, 1.0)
    ids2, mat2, index2 = g.to_csr()
    assert mat2 is not mat
    assert dijkstra(mat2, indices=index2[m])[index2[f]] == pytest.approx(1.5)


def test_zero_length_edges_survive_export() -> None:
    g = ExplorationGraph()
    a, b, c = g.add_history((0, 0, 0)), g.add_history((0, 0, 0)), g.add_history((1, 0, 0))
    g.add_edge(a, b, 0.0)
    g.add_edge(b, c, 1.0)
    ids, mat, index = g.to_csr()
    assert dijkstra(mat, indices=index[a])[index[c]] == pytest.approx(1.0)


def test_copy_is_independent() -> None:
    g, h1, h2, f, m = small()
    c = g.copy()
    c.remove_node(f)
    c.set_position(m, (9, 9, 9))
    c.add_edge(h2, m, 1.0)
    assert g.has_node(f) and g.frontier_of((3, 1, 0)) == f
    assert np.allclose(g.position(m), (1.5, 1.0, 1.0)) and not g.has_edge(h2, m)
    assert c.revision() != g.revision()


def test_copies_share_neighbour_dicts_until_an_edit_on_either_side() -> None:
    g, h1, h2, f, m = small()
    before = [list(g.iter_neighbors(n)) for n in g.nodes()]
    c = g.copy()
    d = c.copy()
    c.add_linked_frontiers(np.array([[0, 0, 0]]), [[0.0, 0.0, 0.0]], [2], [h1, f], [1.0, 2.0])
    d.add_edges([(h1, f, 3.0)])
    d.remove_edge(h1, h2)
    assert [list(g.iter_neighbors(n)) for n in g.nodes()] == before  # neither copy leaks back
    assert [x.edge_count() for x in (g, c, d)] == [len(x.edges()) for x in (g, c, d)] == [3, 5, 3]
    assert c.neighbors(h1) == {h2: 4.0, m: 0.5, 4: 1.0} and c.neighbors(f) == {h2: 2.5, 4: 2.0}
    assert d.neighbors(h1) == {m: 0.5, f: 3.0} and not d.has_node(4)
    g.remove_node(h2)  # the original edits after copying: the copies keep their edges
    assert c.neighbors(f) == {h2: 2.5, 4: 2.0} and d.neighbors(f) == {h2: 2.5, h1: 3.0}
    assert g.neighbors(h1) == {m: 0.5} and g.neighbors(f) == {}


def test_ges_helpers() -> None:
    assert ges_of_position((3.9, -0.1, 0.0), 2.0) == (1, -1, 0)
    assert ges_of_position((3.0, 3.0, 3.0), 2.0, origin=(1.0, 1.0, 1.0)) == (1, 1, 1)
    assert np.allclose(ges_center((1, -1, 0), 2.0), (3.0, -1.0, 1.0))


def test_the_ges_centre_is_the_cubes_or_with_a_box_that_of_its_part_inside() -> None:
    cells = np.array([(0, 0, 0), (0, 0, 1), (9, 19, 1)])
    origin, top = (-10.0, -20.0, 0.0), (10.0, 20.0, 3.2)  # the maze: 3.2 m high
    cube = ges_center(cells, 2.0, origin)
    assert np.allclose(cube, [(-9, -19, 1), (-9, -19, 3), (9, 19, 3)])
    clipped = ges_center(cells, 2.0, origin, top=top)
    assert np.allclose(clipped, [(-9, -19, 1), (-9, -19, 2.6), (9, 19, 2.6)])
    for c, row in zip(cells, clipped, strict=True):  # one GES at a time: the same
        assert np.array_equal(ges_center(tuple(c), 2.0, origin, top=top), row)


def test_bulk_adds_match_single_adds() -> None:
    g, h1, h2, f, m = small()
    ids = g.add_frontiers([(0, 0, 0), (1, 0, 0)], [[1, 1, 1], [3, 1, 1]], extension=True)
    g.add_edges([(ids[0], h1, 1.0), (ids[1], ids[0], 2.0)])
    assert [g.kind(i) for i in ids] == ["F", "F"] and all(g.is_extension(i) for i in ids)
    assert g.frontier_of((1, 0, 0)) == ids[1] and g.neighbors(ids[0]) == {h1: 1.0, ids[1]: 2.0}
    with pytest.raises(ValueError):
        g.add_frontiers([(0, 0, 0)], [[0, 0, 0]])
    with pytest.raises(ValueError):
        g.add_edges([(ids[0], h2, 1.0), (ids[0], 999, 1.0)])
    assert not g.has_edge(ids[0], h2)  # nothing applied from a refused batch


def _fresh_export(g: ExplorationGraph) -> tuple:
    h = g.copy()
    h._csr = h._index = h._coords = h._lut = None  # force the export from the dicts
    return h.to_csr(), h.coords()


def test_linked_frontiers_match_bulk_adds_and_splice_the_cached_export() -> None:
    rng = np.random.default_rng(2)
    for warm in (True, False):
        g, h1, h2, f, m = small()
        if warm:
            g.to_csr()
            g.coords()
        twin = g.copy()
        cells = np.array([[0, 0, 0], [1, 0, 0], [2, 5, 0]])
        pos = rng.normal(size=(3, 3))
        counts, parents = [2, 1, 3], [h1, f, h2, h1, m, f]
        lengths = [1.0, 2.0, 0.0, 3.0, 4.0, 5.0]
        ids = g.add_linked_frontiers(cells, pos, counts, parents, lengths, extension=True)
        tid = twin.add_frontiers([tuple(c) for c in cells.tolist()], pos, extension=True)
        child = np.repeat(tid, counts)
        twin.add_edges(zip(child.tolist(), parents, lengths, strict=True))
        assert ids == tid
        assert [list(g.iter_neighbors(n)) for n in g.nodes()] == [
            list(twin.iter_neighbors(n)) for n in twin.nodes()
        ]
        (ids_a, csr_a, index_a), coords_a = g.to_csr(), g.coords()
        (ids_b, csr_b, index_b), coords_b = _fresh_export(g)
        assert np.array_equal(ids_a, ids_b) and index_a == index_b
        assert np.array_equal(csr_a.indptr, csr_b.indptr)
        assert np.array_equal(csr_a.indices, csr_b.indices)
        assert np.array_equal(csr_a.data, csr_b.data)
        assert np.array_equal(coords_a, coords_b)
        assert np.array_equal(g.rows_of(ids), [index_a[i] for i in ids])
    with pytest.raises(ValueError):
        g.add_linked_frontiers(np.array([[9, 9, 9]]), [[0, 0, 0]], [2], [h1, h1], [1.0, 1.0])
    with pytest.raises(ValueError):
        g.add_linked_frontiers(np.array([[9, 9, 9]]), [[0, 0, 0]], [1], [12345], [1.0])
    with pytest.raises(KeyError):
        g.rows_of([12345])


def test_batch_rows_give_the_ges_tuples_of_ints() -> None:
    from agent.graph import as_ges

    for row in (np.array([3, -1, 7], np.int16), np.array([2, 0, 1], np.uint8), [4, 5, 6],
                np.array([1.9, 2.0, -0.5])):
        want = tuple(int(c) for c in row)
        got = as_ges(row)
        assert got == want and all(type(c) is int for c in got)
    with pytest.raises(ValueError):
        as_ges(np.array([1, 2], np.int64))
