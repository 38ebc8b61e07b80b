site_name: qcsim
site_description: The quarter-car active-suspension rig of Yoshimura et al., simulated in MuJoCo
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - The rig:
      - The rig and its equations: rig.md
      - The model's notes: model.md
      - Controllers and the Assumed choices: controllers.md
      - The literature's controllers: shipped-controllers.md
  - Studies:
      - The reproduction: reproduction.md
      - Frequency response and identification: studies.md
      - Batches, sweeps and Monte Carlo: sweeps.md
      - The suspension benchmark: benchmark.md
      - Watching runs in Rerun: viewer.md
  - Using it:
      - The command line: cli.md
      - The Python API: python-api.md
      - Linear models (python-control): linear-models.md
      - Gymnasium: gym.md
      - Your own controller, roads and metrics: extending.md
      - File formats: formats.md
      - Safe outputs and bad input: safe-outputs.md
  - API reference: reference.md
  - The project:
      - How the numbers are checked: testing.md
      - Speed: speed.md
      - Dependencies: dependencies.md
      - Layout and development: layout.md
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
