# The checks CI runs (.ci/run), before every commit: `pip install -e '.[dev]'`, then
# `pre-commit install`. Local hooks use the tools of the project's own environment (the
# versions pyproject pins), so nothing is fetched from the network when they run.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
      - id: codespell
        name: codespell
        entry: codespell
        language: system
        types: [text]
        exclude: '\.(csv|svg)$'
      - id: pyright
        name: pyright (needs the build/typecheck copy, see .ci/run)
        entry: bash -c 'rm -rf build/typecheck && python -m pip install --quiet --no-deps --target build/typecheck . && pyright'
        language: system
        types: [python]
        pass_filenames: false
