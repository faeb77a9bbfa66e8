"""The paper's second segmentor: a random forest on hand-crafted features."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.ensemble import RandomForestClassifier

from ._flat_forest import FlatForest
from ._persist import check_meta, versions
from ._validation import check_fitted, check_labels, check_shape_matches, check_windows
from .features import feature_names_out, handcrafted_features

__all__ = ["ForestSegmentor"]


class ForestSegmentor(ClassifierMixin, BaseEstimator):
    """Random forest on the appendix's hand-crafted features (Or et al., section II-D-2).

    Parameters
    ----------
    n_estimators : int
        Trees (the paper: 100).
    max_depth : int or None
        None: nodes are expanded until the leaves are pure (the paper).
    rate_hz : float
        Sampling rate of the windows (for derivative and integral features).
    n_jobs : int or None
        Parallel jobs for fitting and prediction.
    random_state : int or None
    preprocess : dict or None
        The preprocessing parameters the windows came from; stored with the model.

    Attributes
    ----------
    classes_ : ndarray of int
    n_samples_, n_channels_ : int
        The window shape seen in ``fit``.
    forest_ : RandomForestClassifier
    flat_forest_ : FlatForest
        The same trees as one node table walked by compiled code; ``predict_proba`` uses it
        (identical probabilities, about a hundred times less latency on a single window).
    tree_depths_ : dict
        Mean, min and max depth of the trees (the paper reports these).
    """

    def __init__(self, *, n_estimators: int = 100, max_depth=None, rate_hz: float = 20.0, n_jobs=None,
                 random_state=None, preprocess=None):
        self.n_estimators = n_estimators
        self.max_depth = max_depth
        self.rate_hz = rate_hz
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.preprocess = preprocess

    def fit(self, X, y):
        X = check_windows(X)
        y = check_labels(y, X.shape[0])
        F = handcrafted_features(X, rate_hz=self.rate_hz)
        self.forest_ = RandomForestClassifier(n_estimators=self.n_estimators, max_depth=self.max_depth,
                                              n_jobs=self.n_jobs, random_state=self.random_state)
        self.forest_.fit(F, y)
        self.flat_forest_ = FlatForest(self.forest_)
        self.classes_ = self.forest_.classes_
        self.n_samples_, self.n_channels_ = X.shape[1], X.shape[2]
        self.n_features_in_ = F.shape[1]
        self.feature_names_out_ = feature_names_out(X.shape[1], X.shape[2])
        depths = np.array([t.get_depth() for t in self.forest_.estimators_])
        self.tree_depths_ = {"mean": float(depths.mean()), "min": int(depths.min()), "max": int(depths.max())}
        return self

    def _features(self, X):
        check_fitted(self)
        X = check_windows(X)
        check_shape_matches(self, X)
        return handcrafted_features(X, rate_hz=self.rate_hz)

    def predict_proba(self, X) -> np.ndarray:
        """Class probabilities, shape (n_windows, n_classes), rows summing to 1."""
        F = self._features(X)
        return self.flat_forest_.predict_proba(F)

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]

    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        check_fitted(self)
        return self.feature_names_out_

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> Path:
        """Save with skops (no code runs on load) plus a JSON of metadata beside it."""
        import skops.io as sio

        check_fitted(self)
        path = Path(path)
        meta = {"kind": "forest", "classes": self.classes_.tolist(), "n_samples": self.n_samples_,
                "n_channels": self.n_channels_, "params": self.get_params(), "preprocess": self.preprocess,
                "tree_depths": self.tree_depths_, "versions": versions()}
        sio.dump({"forest": self.forest_, "meta_json": json.dumps(meta, default=str)}, path)
        return path

    @classmethod
    def load(cls, path, *, n_samples=None, n_channels=None) -> "ForestSegmentor":
        """Load a model saved by :meth:`save`; refuses another window shape when given."""
        import skops.io as sio

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such model file")
        untrusted = sio.get_untrusted_types(file=path)
        allowed = {"sklearn.ensemble._forest.RandomForestClassifier", "sklearn.tree._classes.DecisionTreeClassifier",
                   "sklearn.tree._tree.Tree", "numpy.dtype"}
        bad = [t for t in untrusted if t not in allowed]
        if bad:
            raise ValueError(f"{path}: refusing to load unexpected types {bad}")
        obj = sio.load(path, trusted=untrusted)
        meta = json.loads(obj["meta_json"])
        check_meta(meta, path, expect_kind="forest", n_samples=n_samples, n_channels=n_channels)
        est = cls(**{k: v for k, v in meta["params"].items() if k in cls().get_params()})
        est.forest_ = obj["forest"]
        est.flat_forest_ = FlatForest(est.forest_)
        est.classes_ = np.asarray(meta["classes"])
        est.n_samples_, est.n_channels_ = meta["n_samples"], meta["n_channels"]
        est.n_features_in_ = est.forest_.n_features_in_
        est.feature_names_out_ = feature_names_out(est.n_samples_, est.n_channels_)
        est.tree_depths_ = meta["tree_depths"]
        est.meta_ = meta
        return est
