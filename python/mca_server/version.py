"""The package version, in one place (``mca_server.__version__``, table producers, logs)."""

__version__ = "0.1.0"
