# SPDX-License-Identifier: BSD-3-Clause
"""Graph and scattering clusterer through Python: behaviour, numpy shapes/dtypes, errors."""
import json

import numpy as np
import pytest

import regionmem as rm


def line_graph(n=100, step=2.0, cls=rm.Graph2d, dim=2):
    g = cls()
    pos = np.zeros((n, dim))
    pos[:, 0] = np.arange(n) * step
    g.add_nodes(np.arange(n), pos, headings=np.zeros(n), stamps=np.arange(n, dtype=float))
    for i in range(1, n):
        assert g.add_link(i - 1, i)
    return g


def test_graph_nodes_links_and_arrays():
    g = line_graph(10)
    assert len(g) == 10 and g.link_count == 9
    assert 3 in g and 42 not in g
    assert g.ids().dtype == np.int64 and g.ids().tolist() == list(range(10))
    p = g.positions()
    assert p.shape == (10, 2) and p.dtype == np.float64 and p[4, 0] == 8.0
    ends, kinds = g.links()
    assert ends.shape == (9, 2) and kinds.shape == (9,) and set(kinds.tolist()) == {int(rm.LinkKind.odometry)}
    assert g.add_link(0, 9, rm.LinkKind.loop_closure)
    assert not g.add_link(9, 0, rm.LinkKind.loop_closure)  # already linked: nothing changed
    assert g.link_count == 10 and g.linked(0, 9) and g.degree(0) == 2
    assert (9, rm.LinkKind.loop_closure) in g.neighbors(0)


@pytest.mark.parametrize("make", [
    lambda a: a.astype(np.float32),
    lambda a: np.asfortranarray(a),
    lambda a: a[:, ::-1][:, ::-1],  # a non-contiguous view
])
def test_positions_any_float_dtype_and_order(make):
    pos = np.array([[0.0, 1.0], [2.0, 3.0], [4.5, 5.0]])
    g = rm.Graph2d()
    g.add_nodes(np.array([1, 2, 3]), make(pos))
    np.testing.assert_array_equal(g.positions(), pos)


def test_graph_hostile_input_leaves_graph_unchanged():
    g = line_graph(5)
    with pytest.raises(ValueError, match="duplicate node id 3"):
        g.add_node(3, [0.0, 0.0])
    with pytest.raises(ValueError, match="not finite"):
        g.add_node(7, [np.nan, 0.0])
    with pytest.raises(ValueError, match="not finite"):
        g.add_node(7, [0.0, 0.0], heading=np.inf)
    with pytest.raises(ValueError, match="2 coordinates"):
        g.add_node(7, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="unknown node id 99"):
        g.add_link(0, 99)
    with pytest.raises(ValueError, match="self-link"):
        g.add_link(2, 2)
    with pytest.raises(ValueError, match="duplicate node id 4"):  # all or none
        g.add_nodes(np.array([5, 6, 4]), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="do not match"):
        g.add_nodes(np.array([5, 6]), np.zeros((3, 2)))
    assert len(g) == 5 and g.link_count == 4 and 5 not in g


def test_graph_json_round_trip_and_bad_files(tmp_path):
    g = line_graph(6)
    g.add_link(0, 5, rm.LinkKind.loop_closure)
    path = tmp_path / "g.json"
    g.save(str(path))
    h = rm.Graph2d.load(str(path))
    assert h.ids().tolist() == g.ids().tolist() and h.links()[0].tolist() == g.links()[0].tolist()
    np.testing.assert_array_equal(h.positions(), g.positions())
    assert rm.Graph2d.from_json(g.to_json()).link_count == 6
    with pytest.raises(rm.FormatError):
        rm.Graph3d.from_json(g.to_json())  # dimension 2 read as 3
    (tmp_path / "bad.json").write_text('{"schema": "regionmem.graph/1", "dimension": 2, "nodes": [')
    with pytest.raises(rm.FormatError, match="bad.json"):
        rm.Graph2d.load(str(tmp_path / "bad.json"))
    with pytest.raises(OSError, match="cannot open"):
        rm.Graph2d.load(str(tmp_path / "missing.json"))
    assert issubclass(rm.FormatError, ValueError)


def test_clusterer_splits_a_long_line_into_regions():
    g = line_graph(300)
    c = rm.Clusterer2d(g, desired_cardinality=20)
    ch = c.add_nodes(g.ids())
    assert len(ch.assigned) == 300 and ch.created == sorted(set(ch.created))
    labels = c.labels()
    assert labels.shape == (300,) and labels.min() >= 0
    assert c.region_count > 5  # a 600 m line with n = 20 is many regions
    assert c.regions.tolist() == sorted(set(labels.tolist()))
    # regions are contiguous stretches of the line (scattering keeps them compact)
    for r in c.regions:
        m = np.sort(c.members(int(r)))
        assert (np.diff(m) == 1).all()
        assert c.region_of(int(m[0])) == r
        assert abs(c.centroid(int(r))[0] - 2.0 * m.mean()) < 1e-9
    assert c.threshold > 0 and c.global_mesh == pytest.approx(2.0)


def test_clusterer_3d_and_keepalive():
    c = rm.Clusterer3d(line_graph(40, cls=rm.Graph3d, dim=3), mode="dynamic")
    c.add_nodes(np.arange(40))  # the graph lives on inside the clusterer
    assert c.node_count == 40 and c.mode == "dynamic" and len(c.centroid(0)) == 3


def test_clusterer_hostile_input():
    g = line_graph(5)
    with pytest.raises(ValueError, match="desired_cardinality"):
        rm.Clusterer2d(g, desired_cardinality=-1)
    with pytest.raises(ValueError, match="unknown clustering mode"):
        rm.Clusterer2d(g, mode="bogus")
    c = rm.Clusterer2d(g)
    c.add_node(0)
    with pytest.raises(ValueError, match="unknown node id 77"):
        c.add_node(77)
    with pytest.raises(ValueError):
        c.add_node(0)  # twice
    with pytest.raises(ValueError):
        c.region_of(3)  # not clustered
    with pytest.raises(ValueError):
        c.members(1234)
    assert c.node_count == 1


def test_clusterer_loop_closure_and_json(tmp_path):
    g = line_graph(60)
    c = rm.Clusterer2d(g, desired_cardinality=10, mode="dynamic")
    c.add_nodes(g.ids())
    g.add_link(0, 59, rm.LinkKind.loop_closure)
    ch = c.add_link(0, 59)
    assert isinstance(ch, rm.RegionChanges)
    path = tmp_path / "c.json"
    c.save(str(path))
    d = rm.Clusterer2d.load(str(path), g)
    assert d.labels().tolist() == c.labels().tolist()
    assert json.loads(c.to_json())["schema"] == "regionmem.clustering/1"
    path.write_text(c.to_json().replace("regionmem.clustering/1", "regionmem.clustering/9"))
    with pytest.raises(rm.FormatError):
        rm.Clusterer2d.load(str(path), g)


def test_graph_and_clusterer_removal_and_merge():
    g = line_graph(10)  # one chain 0-1-...-9, 2 m apart: one region
    c = rm.Clusterer2d(g, desired_cardinality=30)
    c.add_nodes(np.arange(10))
    assert c.region_count == 1
    # Taking back the link 4-5 cuts the chain: the region splits in two.
    assert g.remove_link(4, 5) == rm.LinkKind.odometry
    assert not g.linked(4, 5) and g.link_count == 8
    ch = c.remove_link(4, 5)
    assert len(ch.created) == 1 and c.region_of(0) != c.region_of(9)
    assert c.region_of(0) == c.region_of(4) and c.region_of(5) == c.region_of(9)
    # Errors leave both unchanged.
    with pytest.raises(ValueError, match="no link 4-5"):
        g.remove_link(4, 5)
    with pytest.raises(ValueError, match="still has link 0-1"):
        c.remove_link(0, 1)
    # A node: the graph returns its former links, the clusterer takes the neighbour ids.
    former = g.remove_node(9)
    assert former == [(8, rm.LinkKind.odometry)]
    assert 9 not in g and len(g) == 10 and g.live_count == 9
    c.remove_node(9, [n for n, _ in former])
    assert not c.contains(9) and c.node_count == 9
    with pytest.raises(ValueError):
        g.remove_node(9)
    # Rehearsal merge of 7 into 5: 5 inherits 7's link to 8 (the graph makes it), then 7 goes.
    assert g.add_link(5, 8)
    former = g.remove_node(7)
    assert sorted(n for n, _ in former) == [6, 8]
    c.merge_nodes(7, 5, [n for n, _ in former], [8])
    assert not c.contains(7) and c.node_count == 8
    assert c.labels()[7] == -1 and c.region_of(8) == c.region_of(5) == c.region_of(6)
    with pytest.raises(ValueError):
        c.merge_nodes(7, 5, [6, 8], [8])  # 7 is gone: nothing changed
    assert c.node_count == 8
