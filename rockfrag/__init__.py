"""Shared foundations of the rockfrag packages: one code version, one input validation, one exit-code rule.

rockdem, calibration, database, fragmentation and rockfall import from here; nothing here imports them.
"""
from .version import __version__, code_version, source_version, version_text

__all__ = ["__version__", "code_version", "source_version", "version_text"]
