"""fusion: where the vehicle is along a known route, from a phone's IMU.

This package composes :mod:`strapdown` (inertial core) and :mod:`segmentors` (classifiers of
road vibration) with routes, recordings and estimators.

- :class:`RoutePositioner` trains on drives of a route and locates whole recordings;
- :class:`OnlineLocator` locates a drive while it is recorded, from chunks of samples;
- ``python -m fusion train|locate`` does both on phyphox exports from the command line;
- :mod:`fusion.sim` simulates campaigns of drives, :mod:`fusion.benchmark` measures.
"""
from .io import (GnssTrack, PhyphoxFormatError, PhyphoxWarning, Recording, find_exports, read_phyphox,
                 write_phyphox)
from .positioner import PositionerConfig, RateWarning, RoutePositioner
from .online import OnlineFix, OnlineLocator
from .route import Projection, Route, Segments
from .track import Track

__all__ = ["GnssTrack", "PhyphoxFormatError", "PhyphoxWarning", "Recording", "read_phyphox", "write_phyphox",
           "find_exports",
           "Projection", "Route", "Segments", "RoutePositioner", "PositionerConfig", "RateWarning", "Track",
           "OnlineLocator", "OnlineFix"]
