# The checks of .ci/run before each commit: `pip install -e ".[dev]" && pre-commit install`.
# Local hooks run the tools of the active environment, the same versions CI installs.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check
        language: system
        types: [python]
      - id: mypy
        name: mypy (the package, configured in pyproject.toml)
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
