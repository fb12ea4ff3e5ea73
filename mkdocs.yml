site_name: sprl
site_description: Optimal control of linear time-varying systems with fixed endpoints, learned from data without a model
docs_dir: docs
# the build's own hooks and the snippets pages include are not pages of the site
exclude_docs: |
  hooks/
  snippets/
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.indexes, navigation.top, content.code.copy]
  palette:
    primary: indigo
nav:
  - Getting started: index.md
  - The method: method.md
  - How-to guides:
      - Your own plant: howto/own-plant.md
      - Windows and excitation: howto/windows-excitation.md
      - Noisy data: howto/noisy-data.md
      - Reading the error estimates: howto/error-estimates.md
      - Running a study: howto/studies.md
  - Gallery:
      - gallery/index.md
      - gallery/figure1.md
      - gallery/error_vs_epsilon.md
      - gallery/mimo_ltv.md
      - gallery/second_order.md
      - gallery/recorded_noisy.md
      - gallery/pendulum.md
      - gallery/exact_vs_bvp.md
  - Reference:
      - Problem files: reference/problem-files.md
      - Command line and JSON: reference/cli.md
      - Python API: reference/api.md
      - Errors: reference/errors.md
  - Benchmarks: benchmarks.md
  - Reliability: reliability.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [python]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            merge_init_into_class: true
            extensions:
              - docs/hooks/roles.py:SphinxRoles
hooks:
  - docs/hooks/gallery.py
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
extra_javascript:
  - assets/katex/katex.min.js
  - assets/katex/contrib/auto-render.js
  - assets/javascripts/katex-init.js
extra_css:
  - assets/katex/katex.min.css
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
