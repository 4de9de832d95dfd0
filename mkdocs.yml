site_name: jaxheat
site_description: Simulator, benchmark and controller suite for domestic hot-water heaters, in JAX
docs_dir: docs
site_dir: build/site
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - The paper, reproduced: paper.md
  - Your own tank: tank.md
  - Prices and carbon: prices.md
  - A day in a real home: daily.md
  - What a controller knows: information.md
  - Plants: plants.md
  - Fleets: fleet.md
  - Scale-out: scale-out.md
  - The home service: home.md
  - Scoring any policy: scoring.md
  - Inputs, runs and files: files.md
  - Results and benchmarks: results.md
  - Parts: parts.md
  - API reference: api.md
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
