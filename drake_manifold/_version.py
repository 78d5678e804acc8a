"""The package's version, in one place (read by the root face and by the provenance of reports)."""

__version__ = "0.1.0"
