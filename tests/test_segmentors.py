import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

from segmentors import CNNNet, CNNSegmentor, ForestSegmentor, feature_names_out, handcrafted_features
from segmentors.calibration import expected_calibration_error, fit_temperature


def _toy(rng, n=240, k=4, T=40, C=6):
    y = rng.integers(0, k, n)
    X = rng.normal(0, 1, (n, T, C))
    X[:, :, 2] += 0.8 * y[:, None]
    X[:, :, min(4, C - 1)] += np.sin(2 * np.pi * (1 + y[:, None]) * np.arange(T)[None, :] / T)
    return X, y


# --------------------------------------------------------------------------- the CNN
def test_cnn_shapes_and_parameter_count():
    net = CNNNet(6, 40)
    # linear 6*32+32, conv 32*64*3+64, 64*128*5+128, 128*1024*7+1024, BN 2*(64+128+1024),
    # head 1024*40+40
    expected = (6 * 32 + 32) + (32 * 64 * 3 + 64) + (64 * 128 * 5 + 128) + (128 * 1024 * 7 + 1024) \
        + 2 * (64 + 128 + 1024) + (1024 * 40 + 40)
    assert sum(p.numel() for p in net.parameters()) == expected == 1_009_480
    import torch

    out = net(torch.zeros(5, 6, 40))
    assert out.shape == (5, 40)
    assert net(torch.zeros(3, 6, 60)).shape == (3, 40)   # any window length


def test_cnn_overfits_one_small_batch(rng):
    X, y = _toy(rng, n=32)
    est = CNNSegmentor.quick(epochs=60, lr_step=100, batch_size=32, random_state=1).fit(X, y)
    assert np.mean(est.predict(X) == y) == 1.0


def test_cnn_probabilities_and_reproducibility(rng):
    X, y = _toy(rng)
    a = CNNSegmentor.quick(random_state=3, validation_fraction=0.25).fit(X, y)
    b = CNNSegmentor.quick(random_state=3, validation_fraction=0.25).fit(X, y)
    pa = a.predict_proba(X)
    assert pa.shape == (X.shape[0], 4)
    np.testing.assert_allclose(pa.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(pa, b.predict_proba(X))   # bit for bit on the CPU
    assert set(a.calibration_) >= {"temperature", "ece_before", "ece_after"}


def test_cnn_save_load_identical(tmp_path, rng):
    X, y = _toy(rng)
    est = CNNSegmentor.quick(random_state=0).fit(X, y)
    p = est.save(tmp_path / "m.pt")
    back = CNNSegmentor.load(p)
    np.testing.assert_array_equal(est.predict_proba(X), back.predict_proba(X))
    with pytest.raises(ValueError, match=r"trained on windows of 40 samples x 6 channels, not 60 x 6"):
        CNNSegmentor.load(p, n_samples=60, n_channels=6)


def test_cnn_accelerometer_only_and_other_lengths(rng):
    X, y = _toy(rng, T=60, C=3)
    est = CNNSegmentor.quick().fit(X, y)
    assert est.predict_proba(X).shape == (X.shape[0], 4)
    with pytest.raises(ValueError, match=r"fitted on windows of 60 samples x 3 channels; got 40 x 3"):
        est.predict_proba(X[:, :40])


# --------------------------------------------------------------------------- the forest
def test_forest_fit_predict_and_depths(rng):
    X, y = _toy(rng)
    est = ForestSegmentor(n_estimators=30, random_state=0).fit(X, y)
    p = est.predict_proba(X)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert set(est.tree_depths_) == {"mean", "min", "max"}
    assert est.tree_depths_["min"] <= est.tree_depths_["mean"] <= est.tree_depths_["max"]
    assert len(est.get_feature_names_out()) == est.n_features_in_ == 698


def test_flat_forest_equals_scikit_learn(rng):
    # the compiled node-table walk must give scikit-learn's probabilities, also with labels
    # that are not 0..k-1 and with features lying exactly on thresholds
    X, y = _toy(rng, n=300, k=5)
    labels = np.array([3, 7, 8, 20, 21])[y]
    est = ForestSegmentor(n_estimators=25, random_state=2).fit(X, labels)
    Xt, _ = _toy(rng, n=120, k=5)
    F = handcrafted_features(Xt)
    tree = est.forest_.estimators_[0].tree_
    F[0, tree.feature[0]] = tree.threshold[0]
    ref = est.forest_.predict_proba(F)
    np.testing.assert_array_equal(est.flat_forest_.predict_proba(F), ref)
    np.testing.assert_array_equal(est.predict_proba(Xt), est.forest_.predict_proba(handcrafted_features(Xt)))
    np.testing.assert_array_equal(est.classes_, [3, 7, 8, 20, 21])
    with pytest.raises(ValueError, match="features of shape"):
        est.flat_forest_.predict_proba(F[:, :10])


def test_forest_save_load_identical(tmp_path, rng):
    X, y = _toy(rng)
    est = ForestSegmentor(n_estimators=20, random_state=0).fit(X, y)
    p = est.save(tmp_path / "m.skops")
    back = ForestSegmentor.load(p)
    np.testing.assert_array_equal(est.predict_proba(X), back.predict_proba(X))
    with pytest.raises(ValueError, match="not 40 x 3"):
        ForestSegmentor.load(p, n_samples=40, n_channels=3)


def test_estimator_contract(rng):
    # sklearn's estimator_checks assume 2-D input; these are their equivalents for windows
    for est in (ForestSegmentor(n_estimators=5, random_state=0), CNNSegmentor.quick(epochs=1)):
        params = est.get_params()
        c = clone(est)
        assert c.get_params() == params
        assert not [k for k in vars(c) if k.endswith("_")]  # __init__ learns nothing
        X, y = _toy(rng, n=40)
        assert c.fit(X, y) is c
        assert hasattr(c, "classes_")
        np.testing.assert_array_equal(c.classes_, np.arange(4))
        assert c.set_params(**{"random_state" if "random_state" in params else "seed": 1}) is c


@pytest.mark.parametrize("make", [lambda: ForestSegmentor(n_estimators=5), lambda: CNNSegmentor.quick(epochs=1)])
def test_bad_input(make, rng):
    X, y = _toy(rng, n=40)
    with pytest.raises(NotFittedError, match="not fitted yet"):
        make().predict_proba(X)
    bad = X.copy(); bad[3, 5, 2] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf \(first at window 3, sample 5, channel 2\)"):
        make().fit(bad, y)
    with pytest.raises(ValueError, match="must have 3 dimensions"):
        make().fit(X[:, :, 0], y)
    with pytest.raises(ValueError, match="single class"):
        make().fit(X, np.zeros(40, int))
    with pytest.raises(ValueError, match="X has 40 windows but y has 39 labels"):
        make().fit(X, y[:-1])


# --------------------------------------------------------------------------- the features
def _feat(X, name, C=6):
    names = list(feature_names_out(X.shape[1], C))
    return handcrafted_features(X)[:, names.index(name)]


def test_feature_names_and_count():
    names = feature_names_out()
    assert len(names) == 698 == len(set(names))
    assert "ax:mean" in names and "|F{wz}|:max" in names and "var2:A2[wz,wz]" in names
    assert "corr(wy,wz)" in names   # the couplet the paper's list garbles


def test_features_closed_forms():
    T = 40
    X = np.ones((1, T, 6)) * np.array([1.0, -2.0, 3.0, 0.5, 0.0, 4.0])
    assert _feat(X, "ax:mean")[0] == pytest.approx(1.0)
    assert _feat(X, "ay:std")[0] == pytest.approx(0.0, abs=1e-12)
    assert _feat(X, "az^d:max")[0] == pytest.approx(0.0, abs=1e-9)
    assert _feat(X, "ax^i:max")[0] == pytest.approx((T - 1) / 20.0)   # integral of 1 over 39 steps
    assert np.all(np.isfinite(handcrafted_features(X)))               # wy = 0: quotients stay finite
    # a sine of amplitude A at bin k: |F| peaks at A/2 (one-sided, divided by T)
    t = np.arange(T)
    S = np.zeros((1, T, 6)); S[0, :, 3] = 2.0 * np.sin(2 * np.pi * 5 * t / T)
    assert _feat(S, "|F{wx}|:max")[0] == pytest.approx(1.0, rel=1e-9)
    assert _feat(S, "wx:moment2")[0] == pytest.approx(2.0, rel=1e-9)


def test_var2_recovers_simulated_coefficients():
    rng = np.random.default_rng(0)
    T = 4000
    a1, a2 = np.array([0.5, -0.3, 0.9, 0.2, 0.0, 0.6]), np.array([-0.2, 0.1, -0.5, 0.3, 0.4, -0.3])
    x = np.zeros((T, 6))
    for t in range(2, T):
        x[t] = a1 * x[t - 1] + a2 * x[t - 2] + rng.normal(0, 1, 6)
    names = list(feature_names_out(T, 6))
    F = handcrafted_features(x[None])[0]
    ch = ["ax", "ay", "az", "wx", "wy", "wz"]
    for i, c in enumerate(ch):
        assert F[names.index(f"var2:A1[{c},{c}]")] == pytest.approx(a1[i], abs=0.05)
        assert F[names.index(f"var2:A2[{c},{c}]")] == pytest.approx(a2[i], abs=0.05)
    assert abs(F[names.index("var2:A1[ax,wz]")]) < 0.05


def test_features_are_vectorised_not_looped():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 40, 6))
    F = handcrafted_features(X)
    one = np.vstack([handcrafted_features(X[i:i + 1]) for i in range(5)])
    np.testing.assert_allclose(F[:5], one, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- calibration
def test_temperature_scaling_fixes_overconfidence():
    rng = np.random.default_rng(2)
    n, k = 4000, 5
    sm = lambda z: np.exp(z - z.max(1, keepdims=True)) / np.exp(z - z.max(1, keepdims=True)).sum(1, keepdims=True)
    logits = rng.normal(0, 1.5, (n, k))
    p = sm(logits)
    y = (rng.random(n)[:, None] > np.cumsum(p, axis=1)).sum(axis=1)   # labels drawn from p: calibrated
    over = logits * 4.0   # the same model, overconfident
    T = fit_temperature(over, y)
    assert T == pytest.approx(4.0, rel=0.15)
    assert expected_calibration_error(sm(over / T), y) < 0.5 * expected_calibration_error(sm(over), y)


def test_cnn_leaves_the_global_torch_random_state_alone():
    import torch

    from segmentors import CNNSegmentor

    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(40, 40, 6)), np.repeat(np.arange(4), 10)
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    CNNSegmentor.quick(epochs=1, random_state=7).fit(X, y)
    np.testing.assert_array_equal(torch.rand(3).numpy(), expected.numpy())
