site_name: onnverify
site_description: Verified ONN layers as explicit constrained programs, exact ORTSF loop analysis, and certificates for every claim of the ONN+ORTSF paper.
docs_dir: docs
strict: true
exclude_docs: |
  _gen_api.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      # the JSON Schemas and the changelog are included from the repository, never copied
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            docstring_options:
              # many Args/Attributes entries document several names at once ("lb, ub: ..."),
              # which the Google parser warns about; broken links and references still fail
              warn_unknown_params: false
              warn_missing_types: false
              warnings: false
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - 1. Solve my scene (API and CLI): guides/solve.md
      - 2. Certify my scene and my loop: guides/certify.md
      - 3. My own property tests: guides/property-tests.md
      - 4. Compare backends on my problems: guides/compare-backends.md
  - Reference:
      - File formats and JSON Schemas: formats.md
      - QP solvers and backends: solvers.md
      - Backend plug-ins: plugins.md
      - Claims by area: claims.md
      - Topology: topology.md
      - ORTSF loops: ortsf.md
      - Scenes from observations: observations.md
      - Differentiable layers: differentiable.md
  - The paper's findings: findings.md
  - Benchmarks: benchmarks.md
  - Scaling: scaling.md
  - Reliability: reliability.md
  - Architecture: architecture.md
  - API reference:
      - onnverify: api/onnverify.md
      - solvers: api/solvers.md
      - certificates: api/certificates.md
  - Changelog: changelog.md
