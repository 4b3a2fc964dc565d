site_name: footstep_opt
site_description: N-step ALIP/DCM foot placement MPC with adaptive step duration
docs_dir: docs
strict: true
exclude_docs: |
  *.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false

nav:
  - Getting started: index.md
  - Command line: cli.md
  - Output files: outputs.md
  - Formulation: formulation.md
  - Backends: backends.md
  - ALIP-QP baseline: baseline.md
  - Courses: courses.md
  - Closed loops: loops.md
  - Recoverability of pushes: recovery.md
  - Field oracle: field_oracle.md
  - Sweeps on a cluster: cluster.md
  - Design decisions: decisions.md
  - Results: results.md
  - Reproducing: reproducing.md
  - API: api.md
validation:
  links:
    anchors: warn
