site_name: excavator-teleop
site_description: A distributed ROS 2 teleoperation stack for a remotely controlled excavator
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    scheme: slate
    primary: amber
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The operator station: station.md
  - The command path and safety: command-path.md
  - Networks and ns-3: network.md
  - Bags and viewing: bags.md
  - Campaigns: campaigns.md
  - Models and control laws: models.md
  - Architecture: architecture.md
  - API reference: api.md
  - Results: results.md
  - Changelog: changelog.md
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
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
