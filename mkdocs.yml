# The documentation site: pip install ".[docs]" && mkdocs build --strict (tests/test_docs_site.py).
# cli.md, rest.md, layout-json.md, datasets.md and conventions.md are generated at every build by
# the hook docs/gen_reference.py; they are never in docs/.
site_name: seg2reg
site_description: 360° room layout from one equirectangular panorama (Seg2Reg)
docs_dir: docs
theme:
  name: material
  features: [navigation.sections, content.code.copy]
hooks:
  - docs/gen_reference.py
exclude_docs: |
  *.py
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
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
nav:
  - Home: index.md
  - Install: install.md
  - Usage:
      - Command line: usage.md
      - The REST service: service.md
      - The layout JSON's fields: layout-fields.md
  - Reference:
      - CLI: cli.md
      - REST API: rest.md
      - Layout JSON: layout-json.md
      - Conventions: conventions.md
      - Datasets: datasets.md
  - Guides:
      - Training: training.md
      - Fine-tuning: finetune.md
      - Plan source: plan-source.md
      - Upright alignment: alignment.md
      - Pretrained backbones: pretrained-backbones.md
      - Scale-out: scale-out.md
  - Model:
      - Model card: model-card.md
      - Model card details: model-card-details.md
      - Accuracy: accuracy.md
      - Performance: performance.md
  - Project:
      - Architecture: architecture.md
      - Measured facts: measured-facts.md
      - Development: development.md
