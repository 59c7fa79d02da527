"""Exceptions the CLI and pipeline turn into one clear line and exit code 2."""

from __future__ import annotations


class BrrtInputError(ValueError):
    """Bad user input: a malformed file, an unknown key, a non-finite number, an empty cloud...

    The message must name the offending file or key; the CLI prints it on one line and exits 2.
    """


class BrrtTypeError(TypeError):
    """A library function was given an argument of the wrong kind (a tuple for a PlanningProblem, a robot's name
    for a RobotModel): a caller's bug, not bad data. A :class:`TypeError` whose message names the argument and what
    it takes; not a :class:`BrrtInputError`, so that a stage, which records bad data (an invalid problem, a
    rejected scene) and goes on, stops at it instead."""


class ConfigError(BrrtInputError):
    """An unknown, missing or mistyped configuration key (the message names the key)."""


class SettingsError(BrrtInputError):
    """A library settings object's field is out of range or of the wrong type.

    ``str(exc)`` reads ``"<Settings>.<field>: <reason>"``; ``owner``, ``field`` and ``reason`` let a caller that
    built the object from its own config say which of its keys is wrong (``config key 'label_expert.p_goal': ...``)
    without parsing the message.
    """

    def __init__(self, owner: str, field: str, reason: str) -> None:
        super().__init__(f"{owner}.{field}: {reason}")
        self.owner = owner
        self.field = field
        self.reason = reason

    def __reduce__(self) -> tuple:  # so it crosses a process pool whole (the default would call it with one arg)
        return (type(self), (self.owner, self.field, self.reason))


class OutsideGridError(BrrtInputError):
    """A query's start or goal lies outside the grid the network sees (:func:`brrt.learning.check_inside`).

    Its own class so that a caller running many queries (``evaluate``) can record the one query as refused and go
    on, while any other bad input (a checkpoint for another grid, a corrupt grid) still stops it.
    """
