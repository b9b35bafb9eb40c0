# pre-commit install  # then every commit runs these on the changed files
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (tdacm/)
        entry: .venv/bin/mypy
        language: system
        files: ^tdacm/
        types: [python]
        pass_filenames: false
      - id: import-contracts
        name: import contracts (pyproject.toml [tool.importlinter])
        entry: .venv/bin/lint-imports
        language: system
        types: [python]
        pass_filenames: false
      - id: schemas
        name: generated schemas are fresh
        entry: .venv/bin/python -m schemas.generate --check
        language: system
        files: ^schemas/
        pass_filenames: false
