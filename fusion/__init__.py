"""fusion: where the vehicle is along a known route, from a phone's IMU.

This package composes :mod:`strapdown` (inertial core) and :mod:`segmentors` (classifiers of
road vibration) with routes, recordings and estimators.
"""
from .io import GnssTrack, PhyphoxFormatError, Recording, read_phyphox, write_phyphox
from .positioner import PositionerConfig, RoutePositioner
from .online import OnlineFix, OnlineLocator
from .route import Projection, Route, Segments
from .track import Track

__all__ = ["GnssTrack", "PhyphoxFormatError", "Recording", "read_phyphox", "write_phyphox",
           "Projection", "Route", "Segments", "RoutePositioner", "PositionerConfig", "Track",
           "OnlineLocator", "OnlineFix"]
