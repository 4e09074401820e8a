# The docs site (README: Documentation). Build: .venv/bin/mkdocs build --strict (CI does);
# read: .venv/bin/mkdocs serve. Installed by the `docs` extra (scripts/bootstrap.sh --test).
site_name: Suction Studio
site_description: Model-free multi-suction-cup grasp detection for bin picking
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
theme:
  name: material
  font: false            # no web fonts fetched by the reader's browser
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
hooks:
  - docs/hooks/cli_reference.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
markdown_extensions:
  - tables
  - attr_list
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Use it:
      - The dashboard: dashboard.md
      - Detect grasps: detect.md
      - Use it in a cell: cell.md
  - Inputs and checks:
      - Footprint files: footprints.md
      - Scene folders and conversion: scenes.md
      - Workspace: workspace.md
      - Collision check: collision.md
      - "Payload: will it hold?": payload.md
  - How it works:
      - Matching maths: matching.md
      - The quality network: network.md
      - "Quality network: experiment log": network-experiments.md
      - Where this departs from the paper: paper.md
  - Results:
      - Evaluation: evaluation.md
      - Real scenes: real-scenes.md
      - Benchmarks: benchmarks.md
      - Reliability: reliability.md
      - Synthetic scenes: synth.md
  - Reference:
      - CLI reference: cli.md
      - Python API: api.md
