#!/usr/bin/env bash
# Every MuJoCo result of docs/results.md section 0 and the README, re-measured with the
# shipped model and loop settings (scored courses: measurement only, nothing is chosen here).
#
#   bash footstep_studies/mujoco_study.sh OUT [A|B|all]
#
# Two streams for a 2-core machine: A (the seed sweeps, both planners, about 1.5 h) and B (the single
# courses, the paper command, every backend, the ALIP-QP's tuning protocol and the ankle
# studies, about 1.5 h); `all` runs A then B. Every sweep resumes if interrupted. The
# real-time factor is read from `OUT/rtf_flat/summary.json` (`realtime_factor`): run stream B first on
# an otherwise idle machine for it to mean anything.
set -euo pipefail
OUT=${1:?usage: mujoco_study.sh OUT [A|B|all]}
STREAM=${2:-all}
mkdir -p "$OUT"
MJ="--sim mujoco --planner mpc --backend ipopt"
ALL=ipopt,sqp-osqp,sqp-clarabel,mccormick-osqp,mccormick-clarabel,fixed-timing-osqp,sqp-osqp-rti

stream_a() {
  footstep-opt sweep $MJ --profile II,III,IV --seeds 0:20 --workers 1 --out "$OUT/mj_II_IV"
  footstep-opt sweep $MJ --profile II --seeds 0:60 --pushes random:2:25:100 --workers 1 --out "$OUT/mj_push"
  footstep-opt sweep $MJ --profile II,III,IV --seeds 0:20 --ankle on --workers 1 --out "$OUT/mj_II_IV_ankle"
  # the tuned one-step ALIP-QP on the same robot, with and without the ankle strategy
  footstep-opt sweep --sim mujoco --profile II,III,IV --planner qp --backend ipopt --ankle off,on --seeds 0:20 --workers 1 --out "$OUT/mj_qp_II_IV_ankle"
}

stream_b() {
  footstep-opt run $MJ --profile flat --out "$OUT/rtf_flat"
  for L in 0.2 0.3 0.4 0.5; do
    footstep-opt run $MJ --profile flat --L $L --out "$OUT/flat$L"
  done
  footstep-opt run $MJ --profile footstep_studies/push_no150.toml --out "$OUT/no150"
  footstep-opt run $MJ --profile push --out "$OUT/push"
  footstep-opt run $MJ --profile push --ankle on --out "$OUT/push_ankle"
  footstep-opt compare --out "$OUT/compare"
  footstep-opt run --sim mujoco --profile II --seed 0 --planner mpc --backend bnb --out "$OUT/bnb_II0"
  # the baseline's tuning protocol on the same robot (its MuJoCo stage walks this loop)
  footstep-opt tune --out "$OUT/tune" --workers 1
  footstep-opt paper --sim mujoco --workers 1 --out "$OUT/paper_mujoco"
  footstep-opt sweep --sim mujoco --profile II,push --planner mpc --backend $ALL --ankle off,on --seeds 0:1 --workers 1 --out "$OUT/mj_backends"
  python -m footstep_studies.ankle_band --seeds 10 --workers 1 --out "$OUT/ankle_band"
}

case "$STREAM" in
  A) stream_a ;;
  B) stream_b ;;
  all) stream_a; stream_b ;;
  *) echo "stream must be A, B or all, got '$STREAM'" >&2; exit 2 ;;
esac
