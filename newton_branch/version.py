"""The package version (read by ``pyproject.toml`` and the generated files' headers)."""

__version__ = "0.1.0"
