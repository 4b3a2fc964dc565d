#!/usr/bin/env bash
# The reduced-order study behind docs/results.md: every planner, backend and option set
# on the ALIP closed loop. About 1.5 h on 2 cores; each sweep resumes if interrupted.
set -euo pipefail
W=${WORKERS:-2}
ALL=ipopt,sqp-osqp,sqp-clarabel,mccormick-osqp,mccormick-clarabel,fixed-timing-osqp
footstep-opt bench --instances 200 --seed 7 --out runs/bench
footstep-opt sweep --sim rom --profile II --planner mpc,qp --backend $ALL --seeds 0:200 --workers $W --out runs/rom_II_default
footstep-opt sweep --sim rom --profile II --planner mpc,qp --backend $ALL --preset paper --seeds 0:200 --workers $W --out runs/rom_II_paper
footstep-opt sweep --sim rom --profile III,IV --planner mpc,qp --backend ipopt --seeds 0:200 --workers $W --out runs/rom_III_IV
footstep-opt sweep --sim rom --profile I,push --planner mpc,qp --backend $ALL --seeds 0:1 --workers $W --out runs/rom_I_push
footstep-opt sweep --sim rom --profile I,push --planner mpc,qp --backend ipopt --preset paper --seeds 0:1 --workers $W --out runs/rom_I_push_paper
footstep-opt sweep --sim rom --profile II --planner mpc --backend ipopt --horizon 1,2,3,4,6,8 --seeds 0:100 --workers $W --out runs/rom_II_horizon
footstep-opt sweep --sim rom --profile II --planner mpc --backend ipopt --z-target next,paper --z-bounds soft,hard --stones exact,paper --seeds 0:100 --workers $W --out runs/rom_II_options
footstep-opt sweep --sim rom --profile II --planner mpc --backend sqp-osqp-rti --seeds 0:200 --workers $W --out runs/rom_II_rti
for p in II III IV; do footstep-opt viability --profile $p --seeds 0:200 --workers $W --out runs/viab_$p; done
python experiments/plot_horizon.py runs/rom_II_horizon/aggregate.json runs/viab_II/viability.csv runs/fig_success_vs_horizon
