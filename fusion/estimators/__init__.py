"""Estimators of position along the route: the paper's hard logic, the forward HMM, the
along-route Kalman filter, and the dead-reckoning baselines."""
from .baselines import along_route_dr_track, free_inertial_track, level_frame_dr_track
from .hard_logic import paper_logic
from .hmm import HMMConfig, forward_filter, forward_step, move_probabilities, transition_matrix
from .kalman import AlongRouteKFConfig, kf_predict, kf_segment_update, kf_speed_update

__all__ = ["paper_logic", "HMMConfig", "forward_filter", "forward_step", "move_probabilities",
           "transition_matrix", "AlongRouteKFConfig", "kf_predict", "kf_segment_update", "kf_speed_update",
           "free_inertial_track", "level_frame_dr_track", "along_route_dr_track"]
