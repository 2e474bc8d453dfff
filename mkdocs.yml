# The documentation site: `python -m pip install -e ".[docs]" && mkdocs build --strict`
# (tests/test_docs.py builds it). Pages are docs/*.md; the API pages come from the docstrings.
site_name: jaxslosh
site_description: Differentiable, vectorised SPH for liquid sloshing in 2D tanks, on JAX
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
nav:
  - Home: index.md
  - Install: install.md
  - Scenes: scenes.md
  - Tank motion: motion.md
  - Models and auto: models.md
  - Sweeps: sweeps.md
  - Calibration: calibration.md
  - results.h5: results.md
  - Validation: validation.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Provoked failures: provoked_failures.md
  - The method: method.md
  - Notebooks: notebooks.md
  - Architecture: architecture.md
  - API: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - tables
  - toc:
      permalink: true
