# pre-commit install   (then every commit runs these; `pre-commit run --all-files` runs them now)
# The hooks run the tools of the dev extra from the active environment (`. .venv/bin/activate`),
# so that the versions are the ones pyproject.toml pins and no hook needs a download.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude --check
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy
        entry: make -s typecheck
        language: system
        types: [python]
        pass_filenames: false
      - id: check-docs
        name: docs' measured figures match the code and the report
        entry: python scripts/check_docs.py
        language: system
        pass_filenames: false
        files: ^(README\.md|docs/|can_dbc/|tests/|scripts/check_docs\.py)
      - id: no-run-outputs
        name: no run outputs in the checkout (run.csv, sil.csv, report/)
        entry: run outputs belong outside the checkout (see README)
        language: fail
        files: ^(run\.csv|sil\.csv|report/)
