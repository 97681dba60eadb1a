"""warp-paper's version, read from the installed package's metadata: pyproject.toml holds the one
version, and nothing else restates it."""

from importlib.metadata import PackageNotFoundError, version

__all__ = ["__version__"]

try:
    __version__ = version("warp-paper")
except PackageNotFoundError:  # the sources without an installation
    __version__ = "unknown"
