# The HAVE pipeline. Each stage reads params.yaml through have.config and declares here exactly the
# sections it reads, so `dvc exp run -S section.key=value` re-runs only what depends on it.
# Output paths live here only; stage scripts receive them as arguments.
stages:
  theory:
    cmd: >-
      python stages/theory.py --figures reports/figures/theory --tables reports/tables/theory
      --metrics metrics/theory.json
    deps:
      - stages/theory.py
      - have/theory.py
      - have/reporting/theory_report.py
    params:
      - theory
    outs:
      - reports/figures/theory
      - reports/tables/theory
    metrics:
      - metrics/theory.json:
          cache: false

  assets:
    cmd: python stages/assets.py --out data/assets --metrics metrics/assets.json
    deps:
      - stages/assets.py
      - have/sim
    params:
      - assets
      - env
      - oracle
    outs:
      - data/assets
    metrics:
      - metrics/assets.json:
          cache: false

  report:
    cmd: python stages/report.py --reports reports --readme reports/README.md --latex reports/tables.tex
    deps:
      - stages/report.py
      - have/reporting/report.py
      - reports/figures/theory
      - reports/tables/theory
    outs:
      - reports/README.md:
          cache: false
      - reports/tables.tex:
          cache: false
