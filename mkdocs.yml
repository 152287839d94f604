# Documentation site: `pip install -e ".[docs]" && mkdocs build --strict` (CI) or `mkdocs serve`.
# No `nav`: every docs/*.md page is picked up (index first, then by file name), so a new
# topic page needs no edit here.
site_name: cueing — motion cueing for driving simulators
site_description: Vestibular and hexapod models, cueing algorithms, FMI 2.0 co-simulation FMUs
docs_dir: docs
site_dir: site
strict: true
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
  - pymdownx.arithmatex:
      generic: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
