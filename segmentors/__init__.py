"""segmentors: classifiers of road vibration. Windows in, class probabilities out.

They know nothing of routes, recordings or positions: they see windows of shape
``(n_windows, n_samples, n_channels)`` (``(n, 40, 6)`` from the preprocessing P) and integer
labels, and follow the scikit-learn estimator contract.

- :class:`CNNSegmentor` — the paper's 1-D CNN (torch), calibrated by temperature scaling;
- :class:`ForestSegmentor` — the paper's random forest on :func:`handcrafted_features`.
"""
from .calibration import expected_calibration_error, fit_temperature
from .cnn import CNNNet, CNNSegmentor
from .features import feature_names_out, handcrafted_features
from .forest import ForestSegmentor

__all__ = ["CNNNet", "CNNSegmentor", "ForestSegmentor", "handcrafted_features", "feature_names_out",
           "expected_calibration_error", "fit_temperature"]
