"""Exceptions raised by sdfdem.

Every error names the offending thing, its value and the fix, so a user can act on it without
reading the source.
"""


class SdfdemError(Exception):
    """Base class of every error sdfdem raises on purpose."""


class InputError(SdfdemError, ValueError):
    """A parameter, mesh or initial state that sdfdem refuses to run with."""


class MeshError(InputError):
    """A mesh that is not a valid closed, consistently oriented solid."""


class DeviceError(SdfdemError, RuntimeError):
    """A Warp device that was asked for and is not available."""


class CapacityError(SdfdemError, RuntimeError):
    """A fixed-capacity buffer overflowed; the message names the capacity to raise.

    The simulator's state is rolled back to the last checked step before this is raised, so no
    step computed with dropped contacts survives.
    """


class SimulationError(SdfdemError, RuntimeError):
    """The simulation reached a state it cannot continue from (non-finite values and the like)."""
