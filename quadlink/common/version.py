"""quadlink's own version, from the installed distribution's metadata (pyproject.toml)."""

from importlib.metadata import PackageNotFoundError, version

try:
    VERSION = version("quadlink")
except PackageNotFoundError:  # imported from a source tree that was never installed
    VERSION = "0+unknown"
