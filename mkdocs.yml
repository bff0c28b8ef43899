# The agvsim docs site: `make docs` builds it with --strict (a broken link, anchor, snippet or
# API reference fails the build).
site_name: agvsim
site_description: Multi-AGV warehouse routing with reinforcement learning, classical planners and MuJoCo physics
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The warehouse and tasks: warehouse.md
  - Worlds:
      - Adding a world: worlds.md
      - The physics warehouse: physics.md
  - Training:
      - Training: training.md
      - Fleet-scale training: fleet.md
  - Planners:
      - Planners and actors: planners.md
      - Plans at scale: planners-scale.md
  - Validation:
      - Does a grid policy survive physics?: validation.md
      - ADG execution: execution.md
      - Timing: timing.md
  - LoRR problems: lorr.md
  - Rendering: rendering.md
  - Benchmarks: benchmarks.md
  - Results:
      - Headline results: results/index.md
      - Learned routing against planners: results/compare.md
  - Python API: api.md
  - Architecture: architecture.md
  - Development: development.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.superfences
  - pymdownx.snippets:
      # Result tables are included from the files `agvsim results` writes under renders/,
      # never copied by hand; a missing file fails the build.
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            # Docstrings name grouped parameters ("pos, target: ...") and leave types to the
            # signatures: griffe's warnings about either are not errors in these docs.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
