"""Plan one step on two backends from the same state and compare the plans.

Run: ``python examples/plan_one_step.py``. Prints, per backend, the touchdown of the
first stone step (world frame, m), its duration (s) and the solve time (ms); the two
backends solve the same NLP, so their plans agree to the solvers' tolerance.
"""

from __future__ import annotations

import numpy as np

from footstep_opt import api


def main() -> None:
    course = api.load_course("II", seed=0)
    step = course.approach_steps  # the first stone (course steps count the approach too)
    inp = api.start_input(course, step)  # the nominal DCM of that step, the stance foot
    print(f"course {course.label}: step {step} from DCM {np.round(inp.xi, 4)} m "
          f"(stance frame), stance foot {np.round(inp.stance_world, 4)} m")  # fmt: skip
    plans = {}
    for backend in ("ipopt", "sqp-osqp"):
        # approach="self": this planner plans every step itself (no reference approach)
        planner = api.make_planner(backend, horizon=4, approach="self")
        plan = api.plan_step(planner, course, step)
        plans[backend] = plan
        print(f"{backend:>9}: touchdown {np.round(plan.touchdown_world, 4)} m, "
              f"T {plan.T:.4f} s, {plan.status}, solve {plan.solve_ms:.2f} ms")  # fmt: skip
    a, b = plans["ipopt"], plans["sqp-osqp"]
    gap = float(np.max(np.abs(a.touchdown_world - b.touchdown_world)))
    print(f"largest touchdown difference: {gap:.2e} m; duration difference {abs(a.T - b.T):.2e} s")


if __name__ == "__main__":
    main()
