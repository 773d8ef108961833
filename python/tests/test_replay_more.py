# SPDX-License-Identifier: BSD-3-Clause
"""The replay protocols beyond replay(): online, KITTI LiDAR objects, GardensPoint; reports as dicts."""
import math

import numpy as np
import pytest

import regionmem as rm


def circle_laps(path, laps=4, radius=40.0, speed=10.0):
    """A KITTI pose file: `laps` laps of a circle at `speed` m/s, 10 frames per second."""
    step = speed * 0.1 / radius
    n = int(laps * 2 * math.pi / step)
    with open(path, "w") as f:
        for i in range(n):
            a = i * step
            h = a + math.pi / 2
            c, s = math.cos(h), math.sin(h)
            f.write(f"{c} 0 {s} {radius * math.cos(a)} 0 1 0 0 {-s} 0 {c} {radius * math.sin(a)}\n")
    return rm.read_trajectory(str(path), "kitti", node_rate_hz=1.0)


def check_report(r, policies):
    assert r["schema"] == "regionmem.replay/1" and list(r["policies"]) == sorted(policies)
    for name in policies:
        p = r["policies"][name]
        assert 0 <= p["events_detected"] <= r["ground_truth_events"]
        assert len(p["event_detected"]) == r["ground_truth_events"]
        assert p["correct_closures"] <= p["closures_accepted"]


def test_online_protocol_on_a_synthetic_loop(tmp_path):
    t = circle_laps(tmp_path / "laps.txt")
    stages = []
    policies = ["rtabmap", "proximity", "region", "unbounded"]
    r = rm.replay_online(t, policies=policies, wm_size=15, stm_size=5, budget=200,
                         progress=lambda s, d, n: stages.append(s))
    check_report(r, policies)
    assert r["predictor"] == "continual" and r["protocol_sample"] == "online"
    assert r["parameters"]["protocol"] == "online" and r["parameters"]["continual"]["budget"] == 200
    assert r["parameters"]["continual"]["learn_delay"] == 5
    assert r["nodes"] == len(t.sessions[0]) and r["ground_truth_events"] > 0
    assert set(r["online"]) == set(policies)
    for c in r["online"].values():
        assert 0 < c["stored_samples"] <= 200 and 0.0 <= c["top1"] <= 1.0
    assert r["policies"]["region"]["max_wm_size"] <= 15 + 5
    assert r["policies"]["unbounded"]["events_detected"] >= 1
    assert stages
    again = rm.replay_online(t, policies=policies, wm_size=15, stm_size=5, budget=200)
    for name in policies:  # deterministic given the seed (timings aside)
        a, b = r["policies"][name], again["policies"][name]
        assert a["event_detected"] == b["event_detected"] and a["closures_accepted"] == b["closures_accepted"]


def test_online_errors_and_interrupt(tmp_path):
    t = circle_laps(tmp_path / "laps.txt", laps=2)
    with pytest.raises(ValueError, match="unknown policy 'lru'"):
        rm.replay_online(t, policies=["lru"])
    with pytest.raises(ValueError, match="refresh_every"):
        rm.replay_online(t, refresh_every=0)
    with pytest.raises(ValueError, match="no session 9"):
        rm.replay_online(t, [9])

    def stop(stage, done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rm.replay_online(t, progress=stop)


def synthetic_walks(m=60, w=40, d=32, seed=3):
    """A map walk and a second walk of one route: the walk's image i looks like map image i."""
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(m, d))
    base = np.cumsum(base, axis=0) * 0.3 + rng.normal(size=(m, d))  # neighbours look alike
    walk = base[:w] + rng.normal(size=(w, d)) * 0.2
    route = np.stack([np.linspace(0, 1, m), np.sin(np.linspace(0, 3, m)) * 0.3], axis=1)
    return base.astype(np.float32), walk, route


def test_gardens_point_replay_on_synthetic_walks():
    mp, walk, route = synthetic_walks()
    policies = ["rtabmap", "proximity", "region", "unbounded"]
    r = rm.replay_gardens_point(mp, walk, route, "day_right", wm_size=12)
    check_report(r, policies)
    assert r["trajectory"] == "gardens_point/day_right" and r["map"] == "day_left" and r["nodes"] == 100
    assert r["parameters"]["acceptance"]["min_similarity"] == pytest.approx(0.8)
    for name in policies:
        p = r["policies"][name]
        assert len(p["images"]) == 40 and 0 <= p["wm_top1_true"] <= 40
        assert p["wm_top1_true"] == sum(im["best_true"] for im in p["images"])
    # unbounded memory sees every map image: its best candidate is a true match most of the time
    assert r["policies"]["unbounded"]["wm_top1_true"] >= 30
    assert r["policies"]["region"]["max_wm_size"] <= 12 + 10 + 2
    mlp = rm.replay_gardens_point(mp, walk, route, "night_right", policies=["region"], predictor="mlp", epochs=2)
    assert mlp["predictor"].startswith("mlp") and list(mlp["policies"]) == ["region"]


def test_gardens_point_hostile_inputs():
    mp, walk, route = synthetic_walks()
    with pytest.raises(ValueError, match="another walk than the map"):
        rm.replay_gardens_point(mp, walk, route, "day_left")
    with pytest.raises(ValueError, match="route: expected an \\(M, 2\\) array"):
        rm.replay_gardens_point(mp, walk, route[:, :1])
    with pytest.raises(ValueError, match="route positions for"):
        rm.replay_gardens_point(mp, walk, route[:10])
    with pytest.raises(ValueError, match="dimension 32, walk descriptors 31"):
        rm.replay_gardens_point(mp, walk[:, :31], route)
    with pytest.raises(ValueError, match="expected a 2-D array"):
        rm.replay_gardens_point(mp[0], walk, route)
    bad = walk.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        rm.replay_gardens_point(mp, bad, route)
    with pytest.raises(ValueError, match="predictor must be"):
        rm.replay_gardens_point(mp, walk, route, predictor="torch")
    with pytest.raises(ValueError, match="the walk has 60"):
        rm.replay_gardens_point(mp[:40], mp, route[:40])


def test_read_positions(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("0.5,1\n2,3.25\n")
    p = rm.read_positions(str(f))
    assert p.dtype == np.float64 and p.tolist() == [[0.5, 1.0], [2.0, 3.25]]
    f.write_text("0.5,1\n2\n")
    with pytest.raises(rm.FormatError, match="p.csv:2"):
        rm.read_positions(str(f))
    with pytest.raises(OSError):
        rm.read_positions(str(tmp_path / "none.csv"))


def test_kitti_objects_hostile_inputs(tmp_path):
    poses = tmp_path / "poses.txt"
    poses.write_text("".join("1 0 0 %d 0 1 0 0 0 0 1 0\n" % i for i in range(3)))
    with pytest.raises(OSError):
        rm.replay_kitti_objects(str(poses), str(tmp_path / "none.txt"))
    with pytest.raises(OSError):
        rm.replay_kitti_objects(str(tmp_path / "none.txt"), str(poses))
    objects = tmp_path / "objects.txt"
    objects.write_text("garbage line\n")
    with pytest.raises(rm.FormatError, match="objects.txt:1"):
        rm.replay_kitti_objects(str(poses), str(objects))


# ---------------------------------------------------------------- on the evaluation data


@pytest.mark.data
def test_online_on_kitti_00(data_dir):
    t = rm.read_trajectory(str(data_dir / "kitti/poses/00.txt"), "kitti", node_rate_hz=1.0)
    r = rm.replay_online(t, policies=["region", "unbounded"])
    check_report(r, ["region", "unbounded"])
    assert r["nodes"] == 455 and r["ground_truth_events"] > 0
    assert r["policies"]["unbounded"]["events_detected"] >= r["policies"]["region"]["events_detected"] - 1
    assert r["policies"]["region"]["max_wm_size"] <= 50 + 10
    assert r["online"]["region"]["stored_samples"] > 0


@pytest.mark.data
def test_kitti_00_lidar_objects(data_dir):
    r = rm.replay_kitti_objects(str(data_dir / "kitti/poses/00.txt"), str(data_dir / "kitti/objects/00.txt"),
                                policies=["region", "unbounded"], training_views=1)
    check_report(r, ["region", "unbounded"])
    assert r["appearance"] == "kitti-objects" and r["nodes"] == 455 and r["protocol_sample"] == "in-sample"
    u, g = r["policies"]["unbounded"], r["policies"]["region"]
    assert u["events_detected"] > 0 and u["correct_closures"] > u["false_accepts"]
    assert g["max_wm_size"] <= 50 + 10
    with pytest.raises(ValueError, match="not the same sequence"):
        rm.replay_kitti_objects(str(data_dir / "kitti/poses/01.txt"), str(data_dir / "kitti/objects/00.txt"))


@pytest.mark.data
def test_gardens_point_day_right(data_dir):
    gp = data_dir / "gardens_point"
    _, mp = rm.read_descriptors(str(gp / "embeddings/day_left.txt"))
    _, walk = rm.read_descriptors(str(gp / "embeddings/day_right.txt"), mp.shape[1])
    route = rm.read_positions(str(gp / "gp_pos.csv"))
    r = rm.replay_gardens_point(mp, walk, route, "day_right")
    policies = ["rtabmap", "proximity", "region", "unbounded"]
    check_report(r, policies)
    assert r["nodes"] == 400 and r["regions"] > 1
    u, g = r["policies"]["unbounded"], r["policies"]["region"]
    assert len(u["images"]) == 200 and u["wm_top1_true"] > 100  # real embeddings of the same route
    assert g["wm_top1_true"] <= u["wm_top1_true"] and g["max_wm_size"] <= 20 + 10 + 2
