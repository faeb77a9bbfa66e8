"""Input and output: recordings, phyphox exports, route files."""
from .phyphox import (DIALECTS, PhyphoxFormatError, PhyphoxWarning, find_exports, read_phyphox,
                      read_phyphox_sensor, write_phyphox)
from .recording import AlignedImu, GnssTrack, Recording

__all__ = ["AlignedImu", "GnssTrack", "Recording", "read_phyphox", "read_phyphox_sensor",
           "write_phyphox", "find_exports", "PhyphoxFormatError", "PhyphoxWarning", "DIALECTS"]
