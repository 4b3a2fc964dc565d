"""One's own backend: registered under a name, then used in a reduced-order episode.

Run: ``python examples/own_backend.py``. The backend here is IPOPT at a looser tolerance
(a subclass of a shipped backend: a new solver subclasses
:class:`footstep_opt.solvers.base.Backend` and implements ``_solve``). After
``register_backend`` the name works everywhere a backend name does: ``make_planner``,
``run_episode``, and the command line of this process. A distribution makes it permanent
with an entry point (docs/api.md, "Your own backend")::

    [project.entry-points."footstep_opt.backends"]
    ipopt-loose = "mypackage.backends:LooseIpopt"
"""

from __future__ import annotations

from footstep_opt import api
from footstep_opt.solvers.ipopt import IpoptBackend


class LooseIpopt(IpoptBackend):
    """IPOPT with tolerance 1e-6 (the shipped ``ipopt``: 1e-9)."""

    name = "ipopt-loose"

    def __init__(self, horizon, z_bounds="hard", stones="paper", **options):
        super().__init__(horizon, z_bounds, stones, tol=1e-6, **options)


def main() -> None:
    api.register_backend("ipopt-loose", LooseIpopt)
    assert "ipopt-loose" in api.backend_names()
    for backend in ("ipopt", "ipopt-loose"):
        s = api.run_episode("II", backend, seed=1, steps=4).summary
        print(f"{backend:>11}: completed={s['completed']}, RMSE {s['rmse_m']:.5f} m, "
              f"solve median {s['solve_ms']['median']:.2f} ms, "
              f"{s['solver_failures']} solver failures")  # fmt: skip


if __name__ == "__main__":
    main()
