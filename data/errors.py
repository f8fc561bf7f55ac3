"""The project's exceptions: one base, a few specific subclasses."""

from __future__ import annotations


class CableRoutingError(Exception):
    """Base of every error this project raises on purpose."""


class BoardSpecError(CableRoutingError, ValueError):
    """A board file or object is invalid; the message names the field and the value."""


class SequenceError(CableRoutingError, ValueError):
    """A sequence of graph vertices is invalid; the message names the position."""


class InputError(CableRoutingError):
    """An input (image, bag, path file) cannot be read or is not what it should be."""


class GoalError(CableRoutingError, ValueError):
    """A goal file is invalid; the message names the JSON path of the bad field."""


class PlanningError(CableRoutingError):
    """A plan cannot be computed from the given sequences."""


class ScriptError(CableRoutingError):
    """A robot program cannot be written safely (unreachable target, bad robot file)."""


class OutputError(CableRoutingError):
    """An output file or directory cannot be written."""


class SimulationError(CableRoutingError, ValueError):
    """A simulator input is invalid (too short a cable, a bad point); the message names it."""
