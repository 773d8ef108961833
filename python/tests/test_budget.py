# SPDX-License-Identifier: BSD-3-Clause
"""The per-step LTM load budget from Python: RegionMemory(max_loads, region_order) and the replays'
budget keywords, control rows and loads_per_step."""
import numpy as np
import pytest

import regionmem as rm
from test_region_memory import loop_walk
from test_replay_more import circle_laps, synthetic_walks


def fitted_memory(**kw):
    """A region memory over loop_walk's first lap, its predictor fitted on that lap's regions."""
    pos, desc = loop_walk()
    n = len(pos) // 2
    memory = rm.RegionMemory(rm.DefaultRegionPredictor(), capacity=30, stm_size=5, desired_cardinality=15, **kw)
    for i in range(n):
        memory.add_keyframe(i, pos[i], descriptor=desc[i])
        memory.decide(None, False)
    memory.predictor.fit(desc[:n], np.array([memory.region_of(i) for i in range(n)]))
    return memory, pos, desc, n


def most_loads(memory, pos, desc, start):
    """The second lap, hypothesis = the nearest WM candidate in descriptor space: the largest step's loads."""
    most = 0
    for i in range(start, len(pos)):
        memory.add_keyframe(i, pos[i], descriptor=desc[i])
        cand = memory.candidates()
        hyp = int(cand[np.argmin(np.linalg.norm(desc[cand] - desc[i], axis=1))]) if len(cand) else None
        most = max(most, len(memory.decide(hyp, False).retrieved))
    return most


def test_region_memory_budget_caps_every_step():
    assert rm.region_orders == ["oldest-first", "spread", "linked"]
    uncapped, pos, desc, n = fitted_memory()
    assert uncapped.params["max_loads"] == 0 and uncapped.region_order == "oldest-first"
    assert most_loads(uncapped, pos, desc, n) > 2  # the budget below has something to cap
    for order in rm.region_orders:
        capped, pos, desc, n = fitted_memory(max_loads=2, region_order=order)
        assert capped.params["max_loads"] == 2 and capped.region_order == order
        assert 1 <= most_loads(capped, pos, desc, n) <= 2
        # the budget is state (saved), the order is code (a load keyword)
        again = rm.RegionMemory.from_json(capped.to_json(), region_order=order)
        assert again.params["max_loads"] == 2 and again.region_order == order
        assert rm.RegionMemory.from_json(capped.to_json()).region_order == "oldest-first"


def test_region_memory_budget_errors():
    with pytest.raises(ValueError, match="unknown region order 'nearest'"):
        rm.RegionMemory(rm.DefaultRegionPredictor(), region_order="nearest")
    with pytest.raises(ValueError, match="region_order 'spread' needs a policy with region-ranked retrieval"):
        rm.RegionMemory(rm.DefaultRegionPredictor(), policy="rtabmap", region_order="spread")
    with pytest.raises(ValueError, match="max_loads is negative"):
        rm.RegionMemory(rm.DefaultRegionPredictor(), max_loads=-1)
    # the paper's order is every policy's default, so any policy takes it
    assert rm.RegionMemory(rm.DefaultRegionPredictor(), policy="rtabmap", region_order="oldest-first").region_order == (
        "oldest-first")
    text = rm.RegionMemory(rm.DefaultRegionPredictor()).to_json()
    with pytest.raises(ValueError, match="unknown region order"):
        rm.RegionMemory.from_json(text, region_order="x")


def check_budget_rows(r, budget):
    for name, p in r["policies"].items():
        lps = p["loads_per_step"]
        assert set(lps) == {"mean", "p95", "max"} and 0 <= lps["mean"] <= lps["p95"] <= lps["max"]
        assert p["loads_total"] >= lps["max"]
        if name in ("random-uncapped", "rtabmap-raised", "unbounded"):
            assert p["max_loads"] == 0
        else:
            assert p["max_loads"] == budget and lps["max"] <= budget, name


def test_replays_take_the_budget_and_the_control_rows(tmp_path):
    assert rm.replay_policies == rm.policies + ["region-oldest-first", "random", "random-uncapped", "oracle-region",
                                                "rtabmap-raised", "rtabmap-no-rehearsal", "region+rehearsal"]
    t = circle_laps(tmp_path / "laps.txt")
    rows = ["region", "region-oldest-first", "random", "random-uncapped", "oracle-region", "rtabmap-raised"]
    r = rm.replay(t, policies=rows, wm_size=15, stm_size=5, max_loads=2, region_order="spread", control_seed=3,
                  raised_retrieved=3, raised_local_retrieved=1)
    check_budget_rows(r, 2)
    uncapped = rm.replay(t, policies=["region"], wm_size=15, stm_size=5)
    assert uncapped["policies"]["region"]["max_loads"] == 0
    assert uncapped["policies"]["region"]["loads_per_step"]["max"] > 2  # the budget had something to cap
    # rtabmap-raised loads at most its raised counts (3 + 1) in a step
    assert r["policies"]["rtabmap-raised"]["loads_per_step"]["max"] <= 4
    online = rm.replay_online(t, policies=["region", "random"], wm_size=15, stm_size=5, budget=200, max_loads=1)
    check_budget_rows(online, 1)
    mp, walk, route = synthetic_walks()
    gp = rm.replay_gardens_point(mp, walk, route, "day_right", policies=["region", "random", "oracle-region"],
                                 wm_size=12, max_loads=1, control_seed=2)
    check_budget_rows(gp, 1)
    with pytest.raises(ValueError, match="unknown region order 'nearest'"):
        rm.replay(t, policies=["region"], region_order="nearest")
    with pytest.raises(ValueError, match="unknown policy 'random-capped'"):
        rm.replay_online(t, policies=["random-capped"])
