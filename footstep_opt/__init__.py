"""footstep_opt: N-step ALIP/DCM foot placement MPC with adaptive step duration."""

__version__ = "0.1.0"

# Stone fields register their course kind (profile name and file kind "field") with
# footstep_opt.terrain, which knows no kind of course but its own sequences of stones.
from footstep_opt import stone_field as _stone_field  # noqa: E402, F401
