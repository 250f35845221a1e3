# The docs site: mkdocs build --strict -f arm_mj/docs/mkdocs.yml (tests/test_docs.py builds it),
# mkdocs serve -f arm_mj/docs/mkdocs.yml to read it at http://127.0.0.1:8000 while editing.
site_name: arm_mj
site_description: A MuJoCo reaching benchmark for robot arms, with a PyTorch DDPG-family learner
docs_dir: pages
# Paths are relative to this file: out/ at the repository root is ignored by git and not packaged.
site_dir: ../../out/site

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    scheme: default
    primary: indigo

hooks:
  - hooks.py

# Edits to what the hooks and mkdocstrings read rebuild the served site too.
watch:
  - ../../README.md
  - ../../benchmarks/scores/README.md
  - ../../benchmarks/figures

nav:
  - Home: index.md
  - Arms:
      - Planar arms (2 and 3 links): arms/planar.md
      - Generated planar arms (2 to 8 links): arms/generated.md
      - Spatial arms: arms/spatial.md
  - Benchmark protocol: benchmark.md
  - Results: results.md
  - CLI reference: cli.md
  - API reference:
      - arm_mj.benchmark: api/benchmark.md
      - Environments: api/env.md
      - Configuration: api/config.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [../..]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
