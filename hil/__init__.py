"""Hardware-in-the-loop bench for DPF + PI control of piezo nanopositioning stages."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("piezo-hil")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
