# SPDX-License-Identifier: BSD-3-Clause
"""RegionMemory's session save / load (regionmem.session/1, the document C++ RegionMemory::save
writes), the memory's state accessors, and the proximity policy."""
import json
import os
import subprocess

import numpy as np
import pytest

import regionmem as rm
from test_region_memory import drive, loop_walk

POLICIES = ["region", "rtabmap", "proximity", "unbounded"]


def fitted(kind, x, y):
    if kind == "default":
        p = rm.DefaultRegionPredictor()
    elif kind == "mlp":
        p = rm.MlpRegionPredictor(hidden=[16], max_epochs=3, seed=1)
    elif kind == "centroid":
        p = rm.CentroidRegionPredictor()
    else:
        p = rm.KnnRegionPredictor(k=3)
    p.fit(x, y)
    return p


SCHEMA = {"default": "regionmem.adaptive/1", "mlp": "regionmem.mlp/1", "centroid": "regionmem.centroid/1",
          "knn": "regionmem.knn/1"}
TYPE = {"default": rm.DefaultRegionPredictor, "mlp": rm.MlpRegionPredictor, "centroid": rm.CentroidRegionPredictor,
        "knn": rm.KnnRegionPredictor}


def explored(kind, policy):
    """A memory that drove one lap, fitted its predictor on the lap's regions, drove a bit more."""
    pos, desc = loop_walk()
    n = len(pos) // 2
    explore = rm.RegionMemory(None, policy=policy, capacity=25, stm_size=4, desired_cardinality=12)
    drive(explore, pos[:n], desc[:n])
    labels = np.array([explore.region_of(i) for i in range(n)])
    memory = rm.RegionMemory(fitted(kind, desc[:n], labels), policy=policy, capacity=25, stm_size=4,
                             desired_cardinality=12)
    drive(memory, pos[: n + 20], desc[: n + 20])
    return memory, pos, desc, n + 20


def steps(memory, pos, desc, start, stop):
    """Keyframes start..stop-1 with a hypothesis: the decisions, scores and regions they produce."""
    out = []
    for i in range(start, stop):
        kf = memory.add_keyframe(i, pos[i], descriptor=desc[i])
        cand = memory.candidates()
        hyp = int(cand[np.argmin(np.linalg.norm(desc[cand] - desc[i], axis=1))]) if len(cand) else None
        d = memory.decide(hyp, False)
        out.append((kf.scores[0].tolist(), kf.scores[1].tolist(), d.retrieved.tolist(), d.transferred.tolist(),
                    memory.region_of(i)))
    return out


@pytest.mark.parametrize("kind", ["default", "mlp", "centroid", "knn"])
@pytest.mark.parametrize("policy", POLICIES)
def test_save_load_is_exact(kind, policy, tmp_path):
    memory, pos, desc, at = explored(kind, policy)
    path = tmp_path / "s.json"
    memory.save(str(path))
    doc = json.loads(path.read_text())
    assert doc["schema"] == "regionmem.session/2"
    assert set(doc) == {"schema", "graph", "clustering", "predictor", "ema", "memory"}
    assert doc["predictor"]["schema"] == SCHEMA[kind]
    assert doc["predictor"] == json.loads(memory.predictor.to_json())  # the model's own document
    assert path.read_text() == memory.to_json() + "\n"  # the file: the document and a newline

    loaded = rm.RegionMemory.load(str(path), policy=policy)
    assert isinstance(loaded.predictor, TYPE[kind]) and loaded.predictor is not memory.predictor
    assert loaded.policy == policy and loaded.sizes() == memory.sizes()
    assert loaded.params == memory.params
    for place in ("stm", "wm", "ltm"):
        assert loaded.memory_ids(place).tolist() == memory.memory_ids(place).tolist()
    assert loaded.ema_scores()[0].tolist() == memory.ema_scores()[0].tolist()
    again = tmp_path / "again.json"
    loaded.save(str(again))
    assert again.read_bytes() == path.read_bytes()  # save -> load -> save: the same bytes
    # The loaded memory goes on exactly as the original.
    assert steps(loaded, pos, desc, at, at + 30) == steps(memory, pos, desc, at, at + 30)
    assert loaded.to_json() == memory.to_json()


def test_the_loaded_predictor_is_the_memorys():
    memory, pos, desc, at = explored("centroid", "region")
    loaded = rm.RegionMemory.from_json(memory.to_json())
    r, s = loaded.predictor.predict(desc[0])
    assert r.tolist() == memory.predictor.predict(desc[0])[0].tolist()
    # refitting through .predictor changes the model the memory uses
    loaded.predictor.fit(desc[:10], np.zeros(10, dtype=np.int64))
    kf = loaded.add_keyframe(at, pos[at], descriptor=desc[at])
    assert kf.scores[0].tolist() == [0]


def test_load_with_a_replacement_predictor():
    memory, pos, desc, at = explored("knn", "rtabmap")
    text = memory.to_json()
    calls = []

    def head(d):
        calls.append(1)
        return np.array([0.25, 0.75])

    f = rm.CallablePredictor(head, desc.shape[1])
    loaded = rm.RegionMemory.from_json(text, policy="rtabmap", predictor=f)
    assert loaded.predictor is f and loaded.sizes() == memory.sizes()
    kf = loaded.add_keyframe(at, pos[at], descriptor=desc[at])
    assert calls == [1] and kf.scores[0].tolist()[:2] == [0, 1]
    loaded.decide()
    with pytest.raises(ValueError, match="CallablePredictor .* no JSON document"):
        loaded.save("/nonexistent/never.json")
    with pytest.raises(ValueError, match="expected a regionmem predictor"):
        rm.RegionMemory.from_json(text, predictor="not a model")


def test_predictors_without_a_document_are_refused(tmp_path, blobs):
    x, y = blobs
    path = tmp_path / "s.json"
    c = rm.RegionMemory(rm.CallablePredictor(lambda d: np.array([0.5]), 16))
    c.add_keyframe(0, [0.0, 0.0], descriptor=x[0])
    c.decide()
    with pytest.raises(ValueError, match="CallablePredictor"):
        c.save(str(path))
    cont = rm.ContinualRegionPredictor()
    cont.fit(x, y)
    with pytest.raises(ValueError, match="ContinualRegionPredictor, which has no JSON document"):
        rm.RegionMemory(cont).to_json()
    assert not path.exists()  # nothing was written


def test_a_memory_with_an_unfitted_model_saves_and_loads_it_unfitted(tmp_path):
    for kind, unfitted in (("adaptive", rm.DefaultRegionPredictor()), ("mlp", rm.MlpRegionPredictor())):
        path = tmp_path / (kind + ".json")
        rm.RegionMemory(unfitted).save(str(path))
        assert json.loads(path.read_text())["predictor"]["schema"] == "regionmem." + kind + "/1"
        back = rm.RegionMemory.load(str(path))
        assert type(back.predictor) is type(unfitted) and back.predictor.dimension == 0
        back.save(str(tmp_path / "again.json"))
        assert (tmp_path / "again.json").read_bytes() == path.read_bytes()


def test_a_memory_without_predictor_saves_an_empty_centroid_model(tmp_path):
    pos, desc = loop_walk(80)
    memory = rm.RegionMemory(None, policy="region", capacity=10, stm_size=2)
    for i in range(len(pos)):
        memory.add_keyframe(i, pos[i])
        memory.decide()
    doc = json.loads(memory.to_json())
    assert doc["predictor"] == {"schema": "regionmem.centroid/1", "regions": [], "centroids": []}
    loaded = rm.RegionMemory.from_json(memory.to_json())
    assert isinstance(loaded.predictor, rm.CentroidRegionPredictor) and loaded.predictor.dimension == 0
    assert loaded.to_json() == memory.to_json()


def test_save_refusals_leave_the_memory_usable(tmp_path):
    memory, pos, desc, at = explored("centroid", "region")
    memory.add_keyframe(at, pos[at], descriptor=desc[at])
    with pytest.raises(ValueError, match="pending"):
        memory.save(str(tmp_path / "p.json"))
    memory.decide()
    with pytest.raises(OSError):
        memory.save(str(tmp_path / "no_such_dir" / "s.json"))
    memory.save(str(tmp_path / "ok.json"))
    p = rm.RegionMemory(None, labelling="prediction")
    p.add_keyframe(0, [0.0, 0.0], region=1)
    p.decide()
    with pytest.raises(ValueError, match="prediction labelling"):
        p.to_json()


def test_hostile_session_files(tmp_path):
    memory, pos, desc, at = explored("centroid", "region")
    good = json.loads(memory.to_json())
    f = tmp_path / "bad.json"

    def load_text(text, **kw):
        f.write_text(text)
        return rm.RegionMemory.load(str(f), **kw)

    with pytest.raises(OSError):
        rm.RegionMemory.load(str(tmp_path / "missing.json"))
    with pytest.raises(rm.FormatError):
        load_text("{ not json")
    with pytest.raises(rm.FormatError):
        load_text(memory.to_json()[:-40])  # truncated
    with pytest.raises(rm.FormatError, match="regionmem.session/2"):
        load_text(json.dumps(dict(good, schema="regionmem.session/9")))
    with pytest.raises(rm.FormatError, match="predictor: document schema is \"regionmem.torch/1\", expected the "
                       "predictor schema \"regionmem.adaptive/1\", \"regionmem.mlp/1\", \"regionmem.centroid/1\" or "
                       "\"regionmem.knn/1\""):
        load_text(json.dumps(dict(good, predictor={"schema": "regionmem.torch/1"})))
    with pytest.raises(rm.FormatError, match="predictor: document: expected a JSON object of the predictor schema"):
        load_text(json.dumps(dict(good, predictor=[1, 2])))
    with pytest.raises(rm.FormatError, match="predictor: .*centroid"):
        load_text(json.dumps(dict(good, predictor={"schema": "regionmem.centroid/1", "regions": [0]})))
    with pytest.raises(rm.FormatError, match="bad.json: memory"):
        bad = json.loads(json.dumps(good))
        bad["memory"]["nodes"][0][0] = 999999  # [id, place, region, weight(, entered)]
        load_text(json.dumps(bad))
    with pytest.raises(rm.FormatError, match="graph: missing"):
        load_text(json.dumps({k: v for k, v in good.items() if k != "graph"}))
    with pytest.raises(rm.FormatError):
        rm.RegionMemory.from_json("[]")
    with pytest.raises(ValueError, match="unknown policy 'lru'"):
        load_text(memory.to_json(), policy="lru")
    assert load_text(memory.to_json()).to_json() == memory.to_json()  # the good one still loads


def test_state_accessors():
    pos, desc = loop_walk()
    memory = rm.RegionMemory(None, policy="region", capacity=20, stm_size=3)
    drive(memory, pos, desc)
    stm, wm, ltm = (memory.memory_ids(p) for p in ("stm", "wm", "ltm"))
    assert stm.dtype == np.int64 and stm.tolist() == list(range(len(pos) - 3, len(pos)))
    sizes = memory.sizes()
    assert (len(stm), len(wm), len(ltm)) == (sizes["stm"], sizes["wm"], sizes["ltm"])
    assert sorted(stm.tolist() + wm.tolist() + ltm.tolist()) == list(range(len(pos)))
    assert sorted(wm.tolist()) == sorted(memory.candidates().tolist())
    assert all(memory.place_of(int(i)) == "ltm" for i in ltm)
    state = memory.memory_state()
    assert state["schema"] == "regionmem.memory/1" and state == json.loads(memory.to_json())["memory"]
    assert memory.last_loop_closure is not None  # drive() accepts closures on the second lap
    assert memory.weight_of(int(wm[0])) >= 0
    with pytest.raises(ValueError, match="unknown place 'ram'"):
        memory.memory_ids("ram")
    assert memory.params["capacity"] == 20 and memory.params["labelling"] == "clustering"


def test_proximity_policy_retrieves_ltm_nodes_near_the_keyframe():
    # A straight drive out, then back along the same line: the proximity policy brings the old
    # nodes near the robot's (global) position back from LTM.
    out = [(float(i), 0.0) for i in range(60)]
    back = [(float(59 - i), 0.5) for i in range(40)]
    pos = np.array(out + back)
    memory = rm.RegionMemory(None, policy="proximity", capacity=10, stm_size=2, grid_cell=5.0)
    retrieved = []
    for i, p in enumerate(pos):
        memory.add_keyframe(i, p)
        d = memory.decide()
        retrieved += [(i, int(v)) for v in d.retrieved]
        assert memory.sizes()["wm"] <= 10 + 10
    assert memory.policy == "proximity" and memory.sizes()["ltm"] > 0
    assert retrieved and all(np.linalg.norm(pos[i] - pos[v]) < 15.0 for i, v in retrieved)
    assert {v for _, v in retrieved} & set(range(20, 50))  # old nodes of the way out came back
    region = rm.RegionMemory(None, policy="region", capacity=10, stm_size=2, grid_cell=5.0)
    for i, p in enumerate(pos):
        region.add_keyframe(i, p)
        region.decide()
    assert region.memory_ids("wm").tolist() != memory.memory_ids("wm").tolist()


def test_a_session_written_by_cpp_loads(tmp_path):
    exe = os.environ.get("REGIONMEM_TOY_HOST")
    if not exe:
        pytest.skip("REGIONMEM_TOY_HOST (the regionmem-toy-host program) is not set: ctest sets it")
    state = tmp_path / "toy.json"
    subprocess.run([exe, "--seed", "2", "--state", str(state)], check=True, capture_output=True, timeout=300)
    loaded = rm.RegionMemory.load(str(state), policy="rtabmap")
    assert isinstance(loaded.predictor, rm.CentroidRegionPredictor) and loaded.predictor.dimension > 0
    assert loaded.sizes()["nodes"] > 100
    resaved = tmp_path / "resaved.json"
    loaded.save(str(resaved))
    assert json.loads(resaved.read_text()) == json.loads(state.read_text())
    assert resaved.read_bytes() == state.read_bytes()
