site_name: gcs_regulator
site_description: Output linear regulation with a hybrid Bézier exosystem, over MAVLink, with a pre-flight dwell-time check
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
hooks:
  - docs/hooks/rst_roles.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The verdict: verdict.md
  - Campaigns: campaign.md
  - Commands:
      - Overview: commands.md
      - check: commands/check.md
      - fly: commands/fly.md
      - sim: commands/sim.md
      - replay: commands/replay.md
      - plan: commands/plan.md
      - identify: commands/identify.md
      - sweep: commands/sweep.md
      - mission: commands/mission.md
      - live: commands/live.md
      - CLI reference: cli.md
      - Mission file: mission-file.md
  - Python API:
      - Worked example: api.md
      - Reference: reference/api.md
  - Safety: safety.md
  - Links: links.md
  - Autopilots: autopilots.md
  - Theory: theory.md
  - Measurements: measurements.md
  - Reproduction: reproduction/report.md
  - Layout: layout.md
