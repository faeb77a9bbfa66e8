"""The drive simulator: the library's embedded default data.

One concept per module: :mod:`.road` (ISO 8608 surface and features), :mod:`.vehicle`
(ride models), :mod:`.drivetrain` (engine and motor vibration), :mod:`.driver` (speed and
line), :mod:`.phone` (mounting, IMU errors, GNSS), :mod:`.geometry` (routes),
:mod:`.drive` (one drive), :mod:`.campaign` (named scenarios on disk), :mod:`.realism`
(figures compared with real recordings).
"""
from .campaign import SCENARIOS, Campaign, DriveRecord, Scenario, load_campaign, make_campaign, read_truth
from .drive import DriveTruth, SimulatedDrive, simulate_drive

__all__ = ["SCENARIOS", "Campaign", "DriveRecord", "Scenario", "load_campaign", "make_campaign",
           "read_truth", "DriveTruth", "SimulatedDrive", "simulate_drive"]
