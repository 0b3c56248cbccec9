site_name: gcf-mesh
site_description: >-
  Grouping consistent formation (GCF) control for nonholonomic robots: a deterministic
  simulator and a Zenoh-based distributed runtime, every robot its own process.
docs_dir: docs
strict: true
hooks:
  - tools/mkdocs_hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    scheme: default
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Writing scenarios:
      - Scenario files: scenarios.md
      - Every field and its bound: scenario-reference.md
  - Simulating: simulating.md
  - Running distributed:
      - The distributed runtime: distributed.md
      - Path-leader failover: failover.md
      - Formation switching: switching.md
  - Joining and several machines: joining.md
  - Network emulation: network.md
  - Security: security.md
  - Recordings and Foxglove: recordings.md
  - Notebooks: notebooks.md
  - Studies: studies.md
  - Formation laws and the paper:
      - The formation laws: model.md
      - Decisions where the paper is ambiguous: decisions.md
      - Reproducing the paper: paper.md
  - Running with ROS 2: ros2.md
  - Reference:
      - Commands: commands.md
  - Design notes:
      - Architecture: design/architecture.md
      - The compiled kernel: design/kernel.md
      - Runtime internals: design/runtime.md
      - Recording internals: design/recording.md
      - Benchmarks: benchmarks.md
      - The test suite: testing.md
      - Where the old README went: design/readme-map.md
