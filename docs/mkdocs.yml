# The documentation site. Build it with `make docs` (docs/build_site.py), not with `mkdocs` alone:
# the script stages docs/ with the generated pages (reference/api.md, cli.md, config.md) and the
# executed notebooks (notebooks/*.ipynb) into build/docs-src/, points WAG_DOCS_STAGING at it, and
# runs `mkdocs build --strict` on this file into site/. Nothing is fetched while building.
#
# Viewing: the pages, the theme, its icons and the search index are all in site/. Two scripts are
# loaded by the browser from a CDN when a page needs them, as no installed package ships a
# standalone copy: MathJax for the equations (pymdownx.arithmatex) and mermaid for the diagrams
# (mkdocs-material loads it itself). Offline, equations show as their TeX source and diagrams as
# their mermaid text.
site_name: wag
site_description: >-
  Wide-Area Geolocalization: city-wide street-to-satellite image geolocalization of a ground agent
  with a Siamese network and a particle filter
copyright: >-
  wag: MIT licence. This site is built offline from the repository (make docs).

docs_dir: !ENV [WAG_DOCS_STAGING, ../build/docs-src]
site_dir: !ENV [WAG_SITE_DIR, ../site]
use_directory_urls: false  # site/ opens from the disk too (file://...)

theme:
  name: material
  font: false  # the system fonts: nothing fetched from Google Fonts
  palette:
    - scheme: default
      primary: teal
      accent: deep orange
      toggle:
        icon: material/weather-night
        name: Dark mode
    - scheme: slate
      primary: teal
      accent: deep orange
      toggle:
        icon: material/weather-sunny
        name: Light mode
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
    - search.suggest
    - toc.follow

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [..]  # the checkout's wag (relative to this file)
          options:
            extensions:
              # the docstrings' :func:`...` and :class:`...` roles become links to their entries
              - !relative $config_dir/reference/reference_pages.py:ReSTRoles
            docstring_style: sphinx  # prose with reST roles (:func:, ``code``); no warning
            show_source: false
            members_order: source
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            docstring_section_style: list
  - mkdocs-jupyter:
      execute: false  # build_site.py executes them (quick mode), or takes make figures' copies
      include: ["notebooks/*.ipynb"]
      include_source: true
      show_input: true
      theme: light
      ignore_h1_titles: true
      remove_tag_config:  # a cell tagged hide-input shows its output only (exercise checks)
        remove_input_tags: [hide-input]
      cache_dir: build/mkdocs-jupyter  # relative to the working folder: build_site.py runs in the root

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - footnotes
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      # a page includes a generated table with  --8<-- "table_retrieval.md"  on its own line;
      # the base is the staging folder's root (a copy of docs/); a missing file fails the build
      base_path: [!relative $docs_dir]
      check_paths: true

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

# the generated tables are included by the pages (snippets), not pages of their own
not_in_nav: |
  /table_*.md
  /vigor_protocols*.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn

# The Notebooks section is filled from wag.figures.notebooks.NOTEBOOKS by build_site.py (titles:
# the number and the first heading up to its colon); the list below is NOTEBOOKS when written.
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - How WAG works: how-wag-works.md
  - Notebooks:
      - notebooks/00_how_wag_works.ipynb
      - notebooks/01_loss_ablation.ipynb
      - notebooks/02_measurement_model.ipynb
      - notebooks/03_chicago.ipynb
      - notebooks/04_singapore.ipynb
      - notebooks/05_compute_and_storage.ipynb
      - notebooks/06_limited_fov.ipynb
  - Results:
      - results/index.md
      - Localisation: results/localisation.md
      - Singapore and VIGOR's protocols: results/vigor-protocols.md
      - Retrieval and the loss ablation: results/retrieval.md
      - The measurement model: results/measurement.md
      - The grid filter: results/grid-filter.md
      - Coarse-to-fine: results/coarse-to-fine.md
      - Compute, storage and scale: results/compute.md
      - A limited field of view: results/limited-fov.md
      - Lost and found: results/lost-and-found.md
  - Guides:
      - Your own robot: guides/own-robot.md
      - Real imagery: guides/real-imagery.md
      - Training your own networks: guides/training.md
      - Ray: guides/ray.md
      - Rerun layouts: guides/rerun.md
  - Reference:
      - API: reference/api.md
      - CLI: reference/cli.md
      - Configuration: reference/config.md
  - Architecture:
      - architecture.md
      - The synthetic world: synthetic-world.md
  - Benchmarks: benchmarks.md
  - Data: data.md
