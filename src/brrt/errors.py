"""Exceptions the CLI and pipeline turn into one clear line and exit code 2."""

from __future__ import annotations


class BrrtInputError(ValueError):
    """Bad user input: a malformed file, an unknown key, a non-finite number, an empty cloud...

    The message must name the offending file or key; the CLI prints it on one line and exits 2.
    """


class ConfigError(BrrtInputError):
    """An unknown, missing or mistyped configuration key (the message names the key)."""
