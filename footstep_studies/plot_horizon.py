"""Success rate against the horizon N on Profile II (ROM), with the oracle's viable band.

Usage: python -m footstep_studies.plot_horizon AGGREGATE.json VIABILITY.csv OUT_PREFIX

Reads the horizon sweep and the oracle of ``footstep_studies/rom_study.sh``; draws the
success-against-horizon figure of docs/results.md.
"""

import sys

from footstep_opt.analysis import figures

if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    agg, viab, out = sys.argv[1:]
    frac, n = figures.oracle_fraction(viab)
    paths = figures.plot_success_vs_horizon(
        agg,
        out,
        oracle=frac,
        oracle_n=n,
        title="Profile II (ROM): success against horizon N, ALIP-MPC (IPOPT)",
    )
    print(" ".join(str(p) for p in paths))
