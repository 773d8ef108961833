# SPDX-License-Identifier: BSD-3-Clause
"""Predictors, EMA, metrics and predictor JSON through Python: behaviour, dtypes, errors."""
import json

import numpy as np
import pytest

import regionmem as rm

SMALL_MLP = dict(hidden=[32], max_epochs=30, batch_size=16, seed=3)


def make(name):
    return {
        "default": lambda: rm.DefaultRegionPredictor(),
        "mlp": lambda: rm.MlpRegionPredictor(**SMALL_MLP),
        "centroid": lambda: rm.CentroidRegionPredictor(),
        "knn": lambda: rm.KnnRegionPredictor(k=3),
        "continual": lambda: rm.ContinualRegionPredictor(),
    }[name]()


ALL = ["default", "mlp", "centroid", "knn", "continual"]


@pytest.mark.parametrize("name", ALL)
def test_fit_predict_separates_blobs(name, blobs):
    x, y = blobs
    p = make(name)
    assert p.dimension == 0
    p.fit(x, y)
    assert p.dimension == 16 and p.regions.tolist() == [0, 1, 2]
    regions, scores = p.predict(x[0])
    assert regions.dtype == np.uint32 and scores.dtype == np.float32 and scores.shape == (3,)
    assert ((scores >= 0) & (scores <= 1)).all()
    r, s = p.predict_many(x)
    assert s.shape == (90, 3) and r.tolist() == [0, 1, 2]
    assert (s.argmax(axis=1) == y).mean() > 0.95
    np.testing.assert_array_equal(s[5], p.predict(x[5])[1])


@pytest.mark.parametrize("name", ALL)
def test_descriptor_dtypes_and_orders_agree(name, blobs):
    x, y = blobs
    p = make(name)
    p.fit(np.asfortranarray(x.astype(np.float64)), y.astype(np.int32))  # converted by numpy
    q = make(name)
    q.fit(x, y)
    ref = q.predict_many(x)[1]
    np.testing.assert_array_equal(p.predict_many(x)[1], ref)
    np.testing.assert_array_equal(q.predict_many(np.asfortranarray(x))[1], ref)
    np.testing.assert_array_equal(q.predict_many(x.astype(np.float64))[1], ref)
    np.testing.assert_array_equal(q.predict(x[3].astype(np.float64))[1], ref[3])
    np.testing.assert_array_equal(q.predict(x.T[:, 3])[1], ref[3])  # strided column view


@pytest.mark.parametrize("name", ALL)
def test_predictor_hostile_input(name, blobs):
    x, y = blobs
    p = make(name)
    with pytest.raises(ValueError):
        p.predict(x[0])  # not fitted
    with pytest.raises(ValueError, match="empty training set"):
        p.fit(np.zeros((0, 16), np.float32), np.zeros(0, int))
    with pytest.raises(ValueError, match="one entry per descriptor row"):
        p.fit(x, y[:10])
    bad = x.copy()
    bad[4, 2] = np.nan
    with pytest.raises(ValueError, match="not finite|is nan"):
        p.fit(bad, y)
    with pytest.raises(ValueError, match="out of range"):
        p.fit(x, y - 1)
    with pytest.raises(ValueError, match="2-D"):
        p.fit(x[0], y[:1])
    assert p.dimension == 0  # nothing above changed the model
    p.fit(x, y)
    with pytest.raises(ValueError, match="expected dimension 16, got 15"):
        p.predict(x[0, :15])
    with pytest.raises(ValueError, match="not finite"):
        p.predict(np.full(16, np.inf, np.float32))
    with pytest.raises(ValueError, match="1-D"):
        p.predict(x[:2])
    with pytest.raises(ValueError), np.errstate(over="ignore"):
        p.predict(np.full(16, 1e300))  # float64 beyond float32 range becomes inf
    with pytest.raises((TypeError, ValueError)):
        p.predict(np.array(["a"] * 16))


def test_mlp_progress_and_keyboard_interrupt_keeps_model(blobs):
    x, y = blobs
    p = rm.MlpRegionPredictor(**SMALL_MLP)
    seen = []
    p.fit(x, y, progress=lambda pr: seen.append((pr.epoch, pr.max_epochs, pr.loss)))
    assert [e for e, _, _ in seen] == list(range(1, len(seen) + 1)) and seen[0][1] == 30
    assert p.epochs_trained == len(seen) and np.isfinite(seen[-1][2])
    before = p.predict_many(x)[1]
    layers_before = [w.copy() for w, _ in p.layers]

    def interrupt(pr):
        if pr.epoch == 3:
            raise KeyboardInterrupt

    q = rm.MlpRegionPredictor(**dict(SMALL_MLP, seed=99))
    with pytest.raises(KeyboardInterrupt):
        q.fit(x, y, progress=interrupt)
    assert q.dimension == 0  # a fresh model stays unfitted
    with pytest.raises(KeyboardInterrupt):
        p.fit(x[:40], y[:40], progress=interrupt)  # a refit on other data, interrupted
    np.testing.assert_array_equal(p.predict_many(x)[1], before)  # strong guarantee
    for w, w0 in zip([w for w, _ in p.layers], layers_before):
        np.testing.assert_array_equal(w, w0)
    with pytest.raises(ZeroDivisionError):
        p.fit(x, y, progress=lambda pr: 1 / 0)  # any Python exception propagates
    np.testing.assert_array_equal(p.predict_many(x)[1], before)


def test_mlp_config_errors():
    with pytest.raises(ValueError, match="unknown option 'hiden'"):
        rm.MlpRegionPredictor(hiden=[3])
    with pytest.raises(ValueError, match="batch_size"):
        rm.MlpRegionPredictor(batch_size=0)
    with pytest.raises(ValueError, match="negative"):
        rm.MlpRegionPredictor(max_epochs=-1)
    with pytest.raises(ValueError, match="negative"):
        rm.KnnRegionPredictor(k=-2)


@pytest.mark.parametrize("name", ["default", "mlp", "centroid", "knn"])
def test_json_round_trip_and_malformed_documents(name, blobs, tmp_path):
    x, y = blobs
    p = make(name)
    p.fit(x, y)
    cls = type(p)
    ref = p.predict_many(x)[1]
    np.testing.assert_array_equal(cls.from_json(p.to_json()).predict_many(x)[1], ref)
    path = tmp_path / "m.json"
    p.save(str(path))
    np.testing.assert_array_equal(cls.load(str(path)).predict_many(x)[1], ref)
    doc = json.loads(p.to_json())
    with pytest.raises(rm.FormatError, match="schema"):
        cls.from_json(json.dumps(dict(doc, schema="regionmem.other/1")))
    with pytest.raises(rm.FormatError):
        cls.from_json(p.to_json()[:-20])  # truncated
    with pytest.raises(rm.FormatError):
        cls.from_json("[1, 2")
    key = {"default": "samples", "mlp": "layers", "centroid": "centroids", "knn": "samples"}[name]
    with pytest.raises(rm.FormatError):
        cls.from_json(json.dumps(dict(doc, **{key: "oops"})))
    with pytest.raises(OSError):
        cls.load(str(tmp_path / "none.json"))
    with pytest.raises(OSError):
        p.save(str(tmp_path / "no" / "dir" / "m.json"))


def test_mlp_set_parameters_and_layers(blobs):
    x, y = blobs
    p = rm.MlpRegionPredictor(**SMALL_MLP)
    p.fit(x, y)
    doc = json.loads(p.to_json())
    q = rm.MlpRegionPredictor()
    q.set_parameters(p.regions, p.layers, np.array(doc["standardize"]["mean"]), np.array(doc["standardize"]["scale"]))
    np.testing.assert_array_equal(q.predict_many(x)[1], p.predict_many(x)[1])
    w, b = p.layers[0]
    assert w.shape == (32, 16) and b.shape == (32,)
    with pytest.raises(ValueError):
        q.set_parameters([0, 1], p.layers)  # 3 outputs, 2 regions
    np.testing.assert_array_equal(q.predict_many(x)[1], p.predict_many(x)[1])  # unchanged


def test_default_observe_and_continual_add(blobs):
    x, y = blobs
    d = rm.DefaultRegionPredictor(k=2)
    d.fit(x, y)
    for row in x[:10] + 1.0:
        d.observe(row)
    assert d.predict(x[0])[1].argmax() == 0
    d.new_condition()
    with pytest.raises(ValueError, match="k"):
        rm.DefaultRegionPredictor(k=0)
    c = rm.ContinualRegionPredictor(budget=50)
    for i, (row, r) in enumerate(zip(x, y)):
        c.add(i, row, int(r))
    assert len(c) == 50 and c.predict(x[-1])[1].argmax() == 2
    with pytest.raises(ValueError, match="budget"):
        rm.ContinualRegionPredictor(budget=0)


def test_ema_matches_the_formula_and_refuses_bad_scores():
    e = rm.EmaFilter(0.25)
    r, s = e.update([0, 2], [0.8, 0.4])
    assert r.tolist() == [0, 2] and s.tolist() == pytest.approx([0.8, 0.4])
    r, s = e.update(np.array([2, 0]), np.array([0.0, 0.0]))  # any order
    assert s.tolist() == pytest.approx([0.75 * 0.8, 0.75 * 0.4])
    with pytest.raises(ValueError, match="outside"):
        e.update([0], [1.5])
    with pytest.raises(ValueError, match="duplicate region 1"):
        e.update([1, 1], [0.1, 0.2])
    with pytest.raises(ValueError, match="outside"):
        e.update([0], [np.nan])
    assert e.scores[1].tolist() == pytest.approx([0.6, 0.3])  # unchanged by the refusals
    with pytest.raises(ValueError, match="alpha"):
        rm.EmaFilter(0.0)


def test_top_k_metrics():
    assert rm.rank_of([0, 1, 2], [0.1, 0.9, 0.5], 2) == 1
    assert rm.rank_of([0, 1, 2], [0.5, 0.5, 0.1], 1) == 1  # ties: smaller region first
    assert rm.rank_of([0, 1], [0.1, 0.9], 7) == 2  # absent
    scores = np.array([[0.9, 0.1, 0.0], [0.2, 0.3, 0.5], [0.1, 0.6, 0.3]], np.float32)
    truths = np.array([0, 0, 2])
    assert rm.top_k_accuracy([0, 1, 2], scores, truths, 1) == pytest.approx(1 / 3)
    assert rm.top_k_accuracy([0, 1, 2], scores, truths, 2) == pytest.approx(2 / 3)
    assert rm.top_k_accuracy([0, 1, 2], np.asfortranarray(scores.astype(float)), truths, 3) == 1.0
    with pytest.raises(ValueError, match="predictions"):
        rm.top_k_accuracy([0, 1, 2], scores, truths[:2], 1)
    with pytest.raises(ValueError, match="regions must be"):
        rm.top_k_accuracy([0, 1], scores, truths, 1)


def test_callable_predictor_outputs_and_errors():
    arr = rm.CallablePredictor(lambda d: np.array([0.2, 0.7]), 4)
    assert arr.predict(np.zeros(4))[0].tolist() == [0, 1]
    pair = rm.CallablePredictor(lambda d: (np.array([5, 3]), np.array([0.1, 0.9])), 4)
    r, s = pair.predict(np.zeros(4))
    assert r.tolist() == [3, 5] and s.tolist() == pytest.approx([0.9, 0.1])
    dct = rm.CallablePredictor(lambda d: {7: float(d[0])}, 4)
    assert dct.predict(np.array([0.5, 0, 0, 0]))[1].tolist() == [0.5]
    with pytest.raises(ValueError, match="outside"):
        rm.CallablePredictor(lambda d: np.array([2.0]), 4).predict(np.zeros(4))
    with pytest.raises(ValueError, match="duplicate"):
        rm.CallablePredictor(lambda d: ([1, 1], [0.1, 0.2]), 4).predict(np.zeros(4))
    with pytest.raises(ValueError, match="expected dimension 4"):
        arr.predict(np.zeros(3))
    with pytest.raises(RuntimeError, match="boom"):
        rm.CallablePredictor(lambda d: (_ for _ in ()).throw(RuntimeError("boom")), 4).predict(np.zeros(4))
    with pytest.raises(ValueError, match="not callable"):
        rm.CallablePredictor(3, 4)
    with pytest.raises(ValueError, match="dimension"):
        rm.CallablePredictor(lambda d: d, 0)


def test_the_predictor_list_is_the_registry(blobs, tmp_path):
    # predict/registry.hpp's names, in order, each bound to its class; every class is accepted by
    # RegionMemory and its saved session loads back as the same class (the schema dispatch
    # iterates the registry); the replays train the in_replay entries and say so when refused
    assert rm.predictors == ["default", "mlp", "centroid", "knn"]
    assert list(rm.predictor_types) == rm.predictors
    assert rm.predictor_types["default"] is rm.DefaultRegionPredictor
    assert rm.predictor_types["knn"] is rm.KnnRegionPredictor
    assert rm.replay_predictors == ["default", "mlp"]
    assert rm.protocols == ["paper", "sessions", "prefix", "online", "gardens-point"]
    x, y = blobs
    for name, cls in rm.predictor_types.items():
        model = make(name)
        assert type(model) is cls
        model.fit(x, y)
        memory = rm.RegionMemory(predictor=model, capacity=5)
        path = str(tmp_path / (name + ".json"))
        memory.save(path)
        assert type(rm.RegionMemory.load(path).predictor) is cls
    poses = tmp_path / "poses.txt"
    poses.write_text("".join(f"1 0 0 {i} 0 1 0 0 0 0 1 0\n" for i in range(30)))
    with pytest.raises(ValueError, match="predictor must be default or mlp, got 'knn'"):
        rm.replay(rm.read_trajectory(str(poses), "kitti"), predictor="knn")
