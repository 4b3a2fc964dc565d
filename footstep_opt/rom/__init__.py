"""Reduced-order closed loop: the exact ALIP (1) with resets (5), pushes and stone checks."""

from footstep_opt.rom.simulator import (
    ROMOptions,
    ROMSimulator,
    force_matrix,
    run_episode,
    touchdown_reset,
    transition_matrices,
)

__all__ = [
    "ROMOptions",
    "ROMSimulator",
    "force_matrix",
    "run_episode",
    "touchdown_reset",
    "transition_matrices",
]
