# pre-commit install   (the same checks `make lint` runs, on the files a commit touches)
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format
        language: system
        types: [python]
      - id: clang-format
        name: clang-format
        entry: .venv/bin/clang-format -i
        language: system
        types_or: [c++, c]
      - id: mypy
        name: mypy (via make lint's package view)
        entry: make -s lint-types
        language: system
        pass_filenames: false
        types: [python]
