"""Experiment drivers: episode specs checked and built once into episodes
(:func:`~footstep_opt.experiments.spec.prepare`, ``spec``) and run
(:func:`~footstep_opt.experiments.spec.run_episode`), sweeps (``sweep``), the paper's
Section V (``paper``, config ``paper.toml``), the ALIP-QP tuning protocol (``tune``), the
solver benchmark and its random instances (``bench``, ``instance_gen``)."""
