"""minco: an experiment runner that reproduces and extends the MInCo paper."""

__version__ = "0.1.0"
