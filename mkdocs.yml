site_name: Turret workbench
site_description: Point-cloud research workbench for a SICK LMS291 on a pan/tilt turret
docs_dir: docs
# included by pages (snippets), or tools: not pages of their own
exclude_docs: |
  generated/
  *.py
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

hooks:
  - docs/hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_submodules: true
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Manual:
      - Getting started: getting-started.md
      - Commands and configuration: commands.md
      - Formats, outputs and conventions: formats.md
      - Filters: filters.md
      - Maps and the pipeline: maps.md
      - LMS291 driver and recordings: lms291.md
      - Simulator and acquisition: simulator.md
      - Real recordings and your own data: data.md
      - Comparative study: study.md
      - The paper side by side: paper.md
      - Benchmarks and faults: benchmarks.md
      - Layout: layout.md
  - API:
      - Overview: api/index.md
      - workbench (core): api/core.md
      - workbench.filters: api/filters.md
      - workbench.maps: api/maps.md
      - workbench.io: api/io.md
      - workbench.viz: api/viz.md
      - workbench.report: api/report.md
      - workbench.study: api/study.md
      - workbench.survey: api/survey.md
      - workbench.app: api/app.md
      - drivers: api/drivers.md
      - drivers.acquire: api/drivers-acquire.md
      - drivers.importers: api/drivers-importers.md
      - drivers.lms2xx: api/drivers-lms2xx.md
      - drivers.recording: api/drivers-recording.md
      - drivers.sim: api/drivers-sim.md
      - drivers.turret: api/drivers-turret.md
      - drivers.urlhandler: api/drivers-urlhandler.md
