"""Estimators of position along the route: the paper's hard logic, the segment-level
forward HMM, the joint filter over position and speed, and the dead-reckoning baselines."""
from .baselines import (along_route_dr_track, constant_speed_track, free_inertial_track, level_frame_dr_track,
                        speed_profile_track)
from .hard_logic import paper_logic
from .hmm import HMMConfig, forward_filter, forward_step, move_probabilities, transition_matrix
from .joint import JointEstimate, JointFilter, JointFilterConfig, JointGrid, speed_transition

__all__ = ["paper_logic", "HMMConfig", "forward_filter", "forward_step", "move_probabilities",
           "transition_matrix", "JointFilter", "JointFilterConfig", "JointGrid", "JointEstimate",
           "speed_transition", "free_inertial_track", "level_frame_dr_track", "along_route_dr_track",
           "constant_speed_track", "speed_profile_track"]
