# SPDX-License-Identifier: BSD-3-Clause
"""The RegionMemory facade with the shipped policies and Python-callable predictors."""
import numpy as np
import pytest

import regionmem as rm


def loop_walk(n=240):
    """A 2-D square loop walked twice: positions (n, 2), descriptors (n, 8) that encode the place."""
    t = np.arange(n) % (n // 2)
    side = (n // 2) // 4
    pos = np.zeros((n, 2))
    for i, k in enumerate(t):
        s, f = divmod(int(k), side)
        pos[i] = [(f, 0), (side, f), (side - f, side), (0, side - f)][s % 4]
    pos *= 3.0
    rng = np.random.default_rng(1)
    desc = np.concatenate([pos / 30.0, rng.normal(size=(n, 6)) * 0.01], axis=1).astype(np.float32)
    return pos, desc


def drive(memory, pos, desc):
    """Keyframes; the hypothesis is the WM candidate nearest in descriptor space; accept within 3 m."""
    stats = {"accepted": 0, "max_wm": 0}
    for i in range(len(pos)):
        kf = memory.add_keyframe(i, pos[i], descriptor=desc[i])
        assert kf.node == i
        cand = memory.candidates()
        hyp, ok = None, False
        if len(cand):
            j = int(cand[np.argmin(np.linalg.norm(desc[cand] - desc[i], axis=1))])
            hyp, ok = j, bool(np.linalg.norm(pos[j] - pos[i]) < 3.0 and abs(i - j) > 20)
        if ok:
            memory.add_loop_closure(j, i)
            stats["accepted"] += 1
        d = memory.decide(hyp, ok)
        assert isinstance(d, rm.Decision)
        stats["max_wm"] = max(stats["max_wm"], memory.sizes()["wm"])
    return stats


def test_the_policy_list_is_the_registry():
    # memory/registry.hpp's names, in order; each one builds a memory, an unknown one is refused
    assert rm.policies == ["region", "rtabmap", "proximity", "unbounded"]
    for name in rm.policies:
        assert rm.RegionMemory(rm.DefaultRegionPredictor(), policy=name).policy == name
    assert rm.RegionMemory(rm.DefaultRegionPredictor()).policy == "region"
    with pytest.raises(ValueError, match="unknown policy 'lru' \\(expected region, rtabmap, proximity or unbounded\\)"):
        rm.RegionMemory(rm.DefaultRegionPredictor(), policy="lru")


@pytest.mark.parametrize("policy", ["region", "rtabmap", "proximity", "unbounded"])
def test_policies_drive_a_loop(policy):
    pos, desc = loop_walk()
    pred = rm.DefaultRegionPredictor()
    memory = rm.RegionMemory(pred, policy=policy, capacity=30, stm_size=5, desired_cardinality=15)
    n = len(pos) // 2
    # fit the predictor on the first lap's regions after driving it
    s = drive(memory, pos[:n], desc[:n])
    labels = np.array([memory.region_of(i) for i in range(n)])
    memory.predictor.fit(desc[:n], labels)  # the memory uses the refitted model from now on
    s2 = drive_rest(memory, pos, desc, n)
    sizes = memory.sizes()
    assert sizes["nodes"] == len(pos) and sizes["stm"] == 5
    if policy == "unbounded":
        assert sizes["wm"] == len(pos) - 5 and sizes["ltm"] == 0
    else:
        assert max(s["max_wm"], s2["max_wm"]) <= 30 + 2  # N, plus what a step may retrieve over it
        assert sizes["ltm"] > 0
    assert len(memory.ema_scores()[0]) > 0  # the refitted predictor scores regions
    assert memory.place_of(0) in ("wm", "ltm") and memory.place_of(len(pos) - 1) == "stm"
    assert memory.positions().shape == (len(pos), 2) and memory.ids()[-1] == len(pos) - 1


def drive_rest(memory, pos, desc, start):
    stats = {"max_wm": 0}
    for i in range(start, len(pos)):
        memory.add_keyframe(i, pos[i], descriptor=desc[i])
        memory.decide(None, False)
        stats["max_wm"] = max(stats["max_wm"], memory.sizes()["wm"])
    return stats


def test_region_policy_keeps_wm_bounded_and_reports_decisions():
    pos, desc = loop_walk()
    memory = rm.RegionMemory(None, policy="region", capacity=20, stm_size=3)
    out = back = 0
    for i in range(len(pos)):
        memory.add_keyframe(i, pos[i])
        d = memory.decide()
        out += len(d.transferred)
        back += len(d.retrieved)
        assert d.transferred.dtype == np.int64
        assert all(memory.place_of(int(v)) == "ltm" for v in d.transferred)
    assert memory.sizes()["wm"] <= 20 and out - back == memory.sizes()["ltm"] > 0


def test_callable_predictor_is_used_by_the_memory():
    calls = []

    def head(d):
        calls.append(d.copy())
        return np.array([0.9, 0.1]) if d[0] < 0.5 else np.array([0.1, 0.9])

    memory = rm.RegionMemory(rm.CallablePredictor(head, 3), policy="region", capacity=10, stm_size=2)
    kf = memory.add_keyframe(0, [0.0, 0.0], descriptor=np.array([0.0, 1.0, 2.0]))
    assert len(calls) == 1 and calls[0].dtype == np.float32 and calls[0].tolist() == [0.0, 1.0, 2.0]
    r, s = kf.scores
    assert r.tolist() == [0, 1] and s.tolist() == pytest.approx([0.9, 0.1])
    memory.decide()
    kf = memory.add_keyframe(1, [1.0, 0.0], descriptor=np.array([1.0, 1.0, 2.0], dtype=np.float64))
    assert kf.scores[1].tolist() == pytest.approx([0.9 * 0.1 + 0.1 * 0.9, 0.9 * 0.9 + 0.1 * 0.1])  # EMA 0.9
    memory.decide()
    assert len(calls) == 2


def test_facade_errors_leave_it_unchanged():
    def bad(d):
        if d[0] > 5:
            raise KeyError("the host's network failed")
        return np.array([0.5])

    memory = rm.RegionMemory(rm.CallablePredictor(bad, 2), capacity=5, stm_size=1)
    memory.add_keyframe(0, [0.0, 0.0], descriptor=[0.0, 0.0])
    with pytest.raises(ValueError, match="still pending"):
        memory.add_keyframe(1, [1.0, 0.0], descriptor=[0.0, 0.0])
    with pytest.raises(ValueError, match="unknown memory node id 12345"):
        memory.decide(12345, True)
    assert memory.pending
    memory.decide()
    with pytest.raises(ValueError, match="no keyframe is pending"):
        memory.decide()
    before = memory.sizes()
    with pytest.raises(KeyError, match="network failed"):
        memory.add_keyframe(1, [1.0, 0.0], descriptor=[9.0, 0.0])
    with pytest.raises(ValueError, match="expected dimension 2, got 3"):
        memory.add_keyframe(1, [1.0, 0.0], descriptor=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="not finite"):
        memory.add_keyframe(1, [np.nan, 0.0], descriptor=[0.0, 0.0])
    with pytest.raises(ValueError, match="duplicate node id 0"):
        memory.add_keyframe(0, [1.0, 0.0], descriptor=[0.0, 0.0])
    with pytest.raises(ValueError, match="region option"):
        memory.add_keyframe(1, [1.0, 0.0], descriptor=[0.0, 0.0], region=3)
    assert memory.sizes() == before and not memory.pending
    memory.add_keyframe(1, [1.0, 0.0], descriptor=[0.0, 0.0])  # still usable
    memory.decide()
    with pytest.raises(ValueError, match="unknown node id 7"):
        memory.add_loop_closure(7, 0)
    with pytest.raises(ValueError, match="twice"):
        memory.update_poses([0, 0], np.zeros((2, 2)))
    memory.update_poses([0], np.array([[0.5, 0.5]]))
    assert memory.positions()[0].tolist() == [0.5, 0.5]


def test_facade_parameter_errors():
    with pytest.raises(ValueError, match="unknown policy 'lru'"):
        rm.RegionMemory(None, policy="lru")
    with pytest.raises(ValueError, match="capacity"):
        rm.RegionMemory(None, capacity=0)
    with pytest.raises(ValueError, match="ema_alpha"):
        rm.RegionMemory(None, ema_alpha=1.5)
    with pytest.raises(ValueError, match="labelling"):
        rm.RegionMemory(None, labelling="magic")
    with pytest.raises(ValueError, match="expected a regionmem predictor"):
        rm.RegionMemory(lambda d: d)  # a bare callable: wrap it in CallablePredictor(fn, D)


def test_prediction_labelling_uses_the_host_region():
    memory = rm.RegionMemory(None, labelling="prediction", capacity=5, stm_size=0)
    memory.add_keyframe(0, [0.0, 0.0], region=4)
    memory.decide()
    assert memory.region_of(0) == 4


def test_removal_and_rehearsal():
    """A rejected closure taken back, a culled node, a rehearsal merge with its weight."""
    pos, desc = loop_walk()
    memory = rm.RegionMemory(rm.DefaultRegionPredictor(), capacity=20)
    drive(memory, pos[:150], desc[:150])
    removal = memory.remove_link(10, 11)  # an odometry link: any link can be taken back
    assert removal.removed_links == [(10, 11, "odometry")]
    assert removal.removed_node is None
    with pytest.raises(ValueError, match="no link 10-11"):
        memory.remove_link(10, 11)  # gone already
    before = memory.sizes()["nodes"]
    gone = memory.remove_node(5)
    assert gone.removed_node == 5 and memory.sizes()["nodes"] == before - 1
    assert 5 not in set(memory.ids().tolist())
    memory.set_weight(148, 2)
    merged = memory.merge_nodes(149, 148)
    assert merged.removed_node == 149
    assert memory.weight_of(148) == 2 + 0 + 1
    memory.add_weight(148, 1)
    assert memory.weight_of(148) == 4
    with pytest.raises(ValueError, match="149"):
        memory.weight_of(149)
    memory.add_keyframe(150, pos[150], descriptor=desc[150])
    with pytest.raises(ValueError, match="pending"):
        memory.remove_node(3)  # refused while a keyframe is pending
    memory.decide(None, False)


def test_asynchronous_loads_confirm_and_fail():
    """load_timeout >= 1: retrieved nodes are pending (not candidates) until confirmed or failed."""
    pos, desc = loop_walk()
    sync = rm.RegionMemory(None, capacity=20)
    with pytest.raises(ValueError, match="synchronous"):
        sync.confirm_loaded(np.array([], dtype=np.int64))
    memory = rm.RegionMemory(None, capacity=20, stm_size=3, load_timeout=2)
    assert memory.params["load_timeout"] == 2
    confirmed = failed = 0
    for i in range(len(pos)):
        memory.add_keyframe(i, pos[i], descriptor=desc[i])
        cand = memory.candidates()
        hyp = int(cand[np.argmin(np.linalg.norm(desc[cand] - desc[i], axis=1))]) if len(cand) else None
        d = memory.decide(hyp, False)
        pending = memory.pending_loads()
        assert set(d.retrieved) <= set(pending)
        assert not set(pending) & set(memory.candidates())
        if len(d.retrieved):
            with pytest.raises(ValueError, match="listed twice"):
                memory.confirm_loaded(np.array([d.retrieved[0], d.retrieved[0]], dtype=np.int64))
            half = d.retrieved[: len(d.retrieved) // 2]
            rest = d.retrieved[len(d.retrieved) // 2:]
            memory.confirm_loaded(half)
            memory.load_failed(rest)
            confirmed += len(half)
            failed += len(rest)
            assert set(half) <= set(memory.candidates())
            assert all(memory.place_of(int(x)) == "ltm" for x in rest)
            with pytest.raises(ValueError, match="not a pending load"):
                memory.load_failed(rest[:1])
        assert memory.sizes()["wm"] <= 20
    assert failed > 0 and len(memory.pending_loads()) == 0


def test_localization_adds_no_node_and_feeds_the_hypothesis_back():
    """localize(): a memory step per query against the fixed map; no node is added."""
    pos, desc = loop_walk()
    memory = rm.RegionMemory(None, capacity=20, stm_size=3)
    drive(memory, pos[:120], desc[:120])
    n = len(memory.ids())
    with pytest.raises(ValueError, match="not a candidate"):
        memory.localize(desc[0], hypothesis=int(memory.memory_ids("ltm")[0]))
    assert len(memory.ids()) == n
    feedback = None
    found = 0
    for i in range(120, 240):
        loc = memory.localize(desc[i], pose=pos[i] if feedback is None else None, hypothesis=feedback)
        assert isinstance(loc["decision"], rm.Decision)
        cand = loc["candidates"]
        assert set(cand) <= set(memory.memory_ids("wm"))
        assert feedback is None or loc["anchor"] == feedback
        feedback = int(cand[np.argmin(np.linalg.norm(desc[cand] - desc[i], axis=1))]) if len(cand) else None
        found += feedback is not None and bool(np.linalg.norm(pos[feedback] - pos[i]) < 3.0)
        assert memory.sizes()["wm"] <= 20
    assert len(memory.ids()) == n and memory.sizes()["stm"] == 3
    assert found > 60
