"""footstep_opt: N-step ALIP/DCM foot placement MPC with adaptive step duration."""

__version__ = "0.1.0"
