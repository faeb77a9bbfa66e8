"""A fitted scikit-learn forest flattened into arrays, walked by compiled code.

scikit-learn's ``RandomForestClassifier.predict_proba`` pays a Python-level cost per tree
(input validation, a thread pool, one call per tree): about 5 ms for 100 trees on one window,
whatever the window. Positioning runs one window every 2 s, so that cost is the latency. Here
the trees are packed into one node table and walked in a compiled loop; the probabilities
equal scikit-learn's (same float32 comparison of the features against the float64
thresholds, same leaf fractions averaged over the trees).
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["FlatForest"]


@numba.njit(cache=True, nogil=True)
def _walk(F, roots, left, right, feature, threshold, value, out):
    n, n_trees = F.shape[0], roots.shape[0]
    for i in range(n):
        for t in range(n_trees):
            node = roots[t]
            while left[node] >= 0:
                if F[i, feature[node]] <= threshold[node]:
                    node = left[node]
                else:
                    node = right[node]
            for k in range(value.shape[1]):
                out[i, k] += value[node, k]
        for k in range(value.shape[1]):
            out[i, k] /= n_trees


class FlatForest:
    """Node table of a fitted forest of single-output classification trees.

    Parameters
    ----------
    forest : sklearn.ensemble.RandomForestClassifier (fitted)
    """

    def __init__(self, forest):
        trees = [est.tree_ for est in forest.estimators_]
        if any(t.n_outputs != 1 for t in trees):
            raise ValueError("only single-output forests can be flattened")
        n_classes = int(np.atleast_1d(forest.n_classes_)[0])
        sizes = np.array([t.node_count for t in trees])
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.roots = offsets.astype(np.int64)
        self.left = np.concatenate([np.where(t.children_left >= 0, t.children_left + o, -1)
                                    for t, o in zip(trees, offsets)]).astype(np.int64)
        self.right = np.concatenate([np.where(t.children_right >= 0, t.children_right + o, -1)
                                     for t, o in zip(trees, offsets)]).astype(np.int64)
        self.feature = np.concatenate([np.maximum(t.feature, 0) for t in trees]).astype(np.int64)
        self.threshold = np.concatenate([t.threshold for t in trees]).astype(np.float64)
        value = np.concatenate([t.value[:, 0, :] for t in trees]).astype(np.float64)
        # leaf fractions, as DecisionTreeClassifier.predict_proba normalises them
        tot = value.sum(axis=1, keepdims=True)
        self.value = np.ascontiguousarray(value / np.where(tot > 0, tot, 1.0))
        self.n_classes = n_classes
        self.n_features = int(forest.n_features_in_)

    def predict_proba(self, F) -> np.ndarray:
        """Mean leaf class fractions over the trees, shape (n, n_classes)."""
        # scikit-learn compares float32 features with float64 thresholds: do the same
        F32 = np.ascontiguousarray(F, dtype=np.float32).astype(np.float64)
        if F32.ndim != 2 or F32.shape[1] != self.n_features:
            raise ValueError(f"expected features of shape (n, {self.n_features}), got {F32.shape}")
        out = np.zeros((F32.shape[0], self.n_classes))
        _walk(F32, self.roots, self.left, self.right, self.feature, self.threshold, self.value, out)
        return out
