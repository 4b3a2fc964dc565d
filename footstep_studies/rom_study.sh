#!/usr/bin/env bash
# The reduced-order study behind docs/results.md: every planner, backend and option set
# on the ALIP closed loop. About 1.5 h on 2 cores; each sweep resumes if interrupted.
# Run from the repository root: bash footstep_studies/rom_study.sh
set -euo pipefail
W=${WORKERS:-2}
ALL=ipopt,sqp-osqp,sqp-clarabel,mccormick-osqp,mccormick-clarabel,fixed-timing-osqp
footstep-opt bench --instances 200 --seed 7 --out runs/bench
footstep-opt sweep --sim rom --profile II --planner mpc,qp --backend $ALL --seeds 0:200 --workers $W --out runs/rom_II_default
footstep-opt sweep --sim rom --profile II --planner mpc,qp --backend $ALL --preset paper --seeds 0:200 --workers $W --out runs/rom_II_paper
footstep-opt sweep --sim rom --profile III,IV --planner mpc,qp --backend ipopt --seeds 0:200 --workers $W --out runs/rom_III_IV
footstep-opt sweep --sim rom --profile I,push --planner mpc,qp --backend $ALL --seeds 0:1 --workers $W --out runs/rom_I_push
footstep-opt sweep --sim rom --profile I,push --planner mpc,qp --backend ipopt --preset paper --seeds 0:1 --workers $W --out runs/rom_I_push_paper
# The ALIP-QP baseline's weights: the tuning protocol (ROM grid + MuJoCo confirmation; its
# output is the packaged footstep_opt/data/alip_qp_tuned.json), then the tuned and the
# Khadiv-ratio QP on the scored profiles (the MPC keeps the paper's weights, untuned).
footstep-opt tune --out runs/tune --workers $W
footstep-opt sweep --sim rom --profile II,III,IV --planner mpc,qp --backend ipopt --qp-weights tuned,khadiv --qp-target stone,gait --seeds 0:200 --workers $W --out runs/rom_qp_II_IV
footstep-opt sweep --sim rom --profile I --planner qp --qp-weights tuned,khadiv --qp-target stone,gait --seeds 0:1 --workers $W --out runs/rom_qp_I
# Horizon: the MPC at N = 1 (its own weights and targets) beside the ALIP-QP (N = 1, tuned).
footstep-opt sweep --sim rom --profile II --planner mpc,qp --backend ipopt --horizon 1,2,3,4,6,8 --seeds 0:100 --workers $W --out runs/rom_II_horizon
footstep-opt sweep --sim rom --profile II --planner mpc --backend ipopt --z-target next,paper --z-bounds soft,hard --stones exact,paper --seeds 0:100 --workers $W --out runs/rom_II_options
footstep-opt sweep --sim rom --profile II --planner mpc --backend sqp-osqp-rti --seeds 0:200 --workers $W --out runs/rom_II_rti
for p in II III IV; do footstep-opt viability --profile $p --seeds 0:200 --workers $W --out runs/viab_$p; done
python -m footstep_studies.plot_horizon runs/rom_II_horizon/aggregate.json runs/viab_II/viability.csv runs/fig_success_vs_horizon
