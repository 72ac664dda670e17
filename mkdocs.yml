site_name: binpick
site_description: A simulated bin-picking testbed for 6D pose estimation of unseen objects
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Getting started: index.md
  - Concepts: concepts.md
  - Command line: cli.md
  - Campaigns and reports: campaigns.md
  - Gymnasium: gymnasium.md
  - pytest plugin: pytest.md
  - Your estimator: estimator.md
  - Your parts: parts.md
  - A BOP dataset: bop.md
  - Totes and suction: totes-and-suction.md
  - The segmenter: segmenter.md
  - MatchU: matchu.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - Troubleshooting: troubleshooting.md
  - Reference:
      - Command-line reference: reference/cli.md
      - Python API: reference/api.md
  - Changelog: changelog.md
  - Assets and licences: licences.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
hooks:
  - docs/hooks/cli_reference.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
