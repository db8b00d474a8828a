# The documentation site: `pip install -c constraints.txt -e ".[docs]"`, then `mkdocs build --strict`
# (the site in site/) or `mkdocs serve -a 127.0.0.1:8000`. The leaderboard pages, every
# <!-- table:NAME --> block (from docs/results/) and the API pages (one mkdocstrings block per module
# of each package) are made at build time by scripts/docs_hooks.py.
site_name: Leader–follower robust-control benchmark
site_description: Learned policies against the neuro-robust controller of Rodriguez-Castellanos et al. (2024) on leader–follower differential-drive robots
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

theme:
  name: material
  font: false      # no web fonts: the site loads nothing from outside itself
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

extra_css:
  - stylesheets/extra.css

hooks:
  - scripts/docs_hooks.py   # the generated pages and tables
  - scripts/docs_math.py    # $$ … $$ blocks typeset as MathML at build time (no script, no network)
  - scripts/docs_links.py   # every relative link reaches a served page or file, or the build fails

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # several parameters described on one line (`a, b: ...`) are not an error
            docstring_options: {warn_unknown_params: false, warn_missing_types: false}
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            # cross-references are Markdown links: [`name`][] resolves name in the docstring's scope (its
            # module's names and imports), [`shown`][full.path] anywhere; undocumented names get an anchor too
            scoped_crossrefs: true
            show_if_no_docstring: true

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - attr_list
  - md_in_html
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.details

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn

# the raw result files the leaderboard pages are made from, and what the site does not serve
exclude_docs: |
  stylesheets/fonts/README.md
  results/**/cells/
  results/**/*.json
  results/**/.lf-evaluate*
  results/*/leaderboard.md
  results/*/paired_*.md
  results/*/robustness_scores.md

not_in_nav: |
  results/

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments: environments.md
  - Scenarios: scenarios.md
  - Controllers: controllers.md
  - Reinforcement learning: reinforcement-learning.md
  - Formation keeping: formation.md
  - Leaderboards and metrics:
      - leaderboards/index.md
      - Paper scenario: leaderboards/paper.md
      - Robustness: leaderboards/robustness.md
      - Held-out: leaderboards/heldout.md
      - Formation, paper scenario: leaderboards/formation-paper.md
      - Formation: leaderboards/formation.md
      - Formation, held-out: leaderboards/formation-heldout.md
  - Past one machine: past-one-machine.md
  - Development: development.md
  - The model: model.md
  - API:
      - common: api/common.md
      - envs: api/envs.md
      - controllers: api/controllers.md
      - evaluation: api/evaluation.md
      - agents: api/agents.md
      - policies: api/policies.md
      - harness: api/harness.md
