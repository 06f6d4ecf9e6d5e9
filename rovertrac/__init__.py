"""rovertrac: the traction controller library (numpy/scipy only)."""

__version__ = "0.1.0"  # the one place the version is written (pyproject.toml reads it; CHANGELOG.md)
