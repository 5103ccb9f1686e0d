site_name: dads
site_description: "DADS: Dynamics-Aware Unsupervised Discovery of Skills (Sharma et al., ICLR 2020) in JAX, with zero-shot planning."
repo_url: https://github.com/google-research/dads
repo_name: original code (google-research/dads)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest
  palette:
    - scheme: default
      primary: indigo

# Every warning fails `mkdocs build --strict` (`make docs`, `make test`): a broken link or anchor,
# a page missing from the nav, an unresolved `::: name` of the API reference.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# The figure summaries beside the PNGs of docs/reproduction/ are data, linked from the
# Reproduction page; hooks/ holds the build's own code.
not_in_nav: |
  /reproduction/*.md
exclude_docs: |
  /hooks/

hooks:
  - docs/hooks/cli_reference.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Guides:
      - Presets and environments: presets.md
      - Zero-shot planning and evaluation: planning.md
      - The run directory and long runs: run-directory.md
      - Sweeps: sweeps.md
  - Python API:
      - Guide: python-api.md
      - Reference: api-reference.md
  - CLI reference: cli.md
  - Methods:
      - DADS (on-policy): methods/dads.md
      - off-DADS (off-policy): methods/off-dads.md
      - DIAYN: methods/diayn.md
      - Hierarchical meta-controller: methods/hierarchical.md
      - Model-based RL (MBRL): methods/mbrl.md
      - Goal-conditioned RL (GCRL): methods/gcrl.md
  - Pretrained skills: pretrained.md
  - Reproduction: reproduction.md
  - Benchmarks: benchmarks.md
  - Reliability: reliability.md
  - Architecture: architecture.md
