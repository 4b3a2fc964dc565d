"""Experiment drivers: episode specs and :func:`~footstep_opt.experiments.spec.run_spec`
(``spec``), sweeps (``sweep``), the paper's Section V (``paper``, config ``paper.toml``),
the solver benchmark and its random instances (``bench``, ``instance_gen``)."""
