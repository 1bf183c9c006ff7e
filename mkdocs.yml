# The docs site. Build it, warnings as errors (a broken link, a missing anchor, a page
# missing from the nav, a link to a repository file that is not there), with
#
#   .venv/bin/python -m mkdocs build --strict        # into site/
#   .venv/bin/python -m mkdocs serve                 # preview on 127.0.0.1:8000
#
# docs/hooks.py generates the reference pages (config, CLI, wire format), the cluster guide
# and the changelog from their sources, and makes the repository-relative links of the
# pages (the way GitHub renders them) work on the site.
site_name: MPO
site_description: Multi-agent PPO over many parallel MuJoCo scenes, as a distributed Ray + gRPC actor-learner service
docs_dir: docs
site_dir: site
use_directory_urls: false  # reference/config.html: the site also works opened from disk
strict: true

exclude_docs: |
  *.py
  __pycache__/

hooks:
  - docs/hooks.py

# mkdocs serve rebuilds when the sources of the generated pages change too
watch:
  - protos/README.md
  - deploy/README.md
  - learner/contract/config.py
  - learner/app/cli

extra_css:
  - stylesheets/mpo.css

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Guides:
      - Training: guides/training.md
      - Your own env: guides/own-env.md
      - Evaluating: guides/evaluating.md
      - A Ray cluster and KubeRay: guides/cluster.md
      - Serving a policy: guides/serving.md
      - Monitoring: guides/monitoring.md
  - Reference:
      - Configuration: reference/config.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
      - Wire format: reference/wire.md
  - Results: results.md
  - Scaling: scaling.md
  - GPU check: device_check.md
  - Changelog: changelog.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  font: false  # the system's fonts: the site fetches nothing from elsewhere (works offline)
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - navigation.indexes
    - toc.follow
    - search.highlight
    - content.code.copy
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

markdown_extensions:
  - toc:
      permalink: true
      # GitHub's anchors (lower case, punctuation dropped, each space a hyphen), so that
      # links such as results.md#c-the-number-of-scenes-mpo-with-m--1-2-4 work on both
      slugify: !!python/object/apply:pymdownx.slugs.slugify
        kwds:
          case: lower
  - tables
  - admonition
  - attr_list
  - md_in_html
  - def_list
  - footnotes
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.tabbed:
      alternate_style: true
