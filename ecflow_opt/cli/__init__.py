"""The ``ecflow`` command line: ``ecflow demo | train | collect-demos | metaworld | data``."""

from .main import main

__all__ = ["main"]
