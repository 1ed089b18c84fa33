"""sdfdem: discrete element simulation of irregular rigid particles with SDF contact, on Warp."""

import os as _os

# In a source checkout the kernels/ and scenes/ folders sit beside this package; pyproject maps
# them to sdfdem.kernels and sdfdem.scenes for installs. Importing straight from a checkout (a
# script run from the repository root) finds them here instead.
_root = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
if not _os.path.isdir(_os.path.join(_os.path.dirname(__file__), "kernels")) and _os.path.isfile(
    _os.path.join(_root, "kernels", "__init__.py")
):
    __path__.append(_root)  # noqa: F821 (package __path__)

from .builder import SceneBuilder
from .errors import CapacityError, DeviceError, InputError, MeshError, SdfdemError, SimulationError
from .features import ContactModel, ContactReduction, Features, NormalForce, SdfSampler
from .materials import Material
from .shapes import SdfGrid, Shape
from .simulator import Simulator

__version__ = "0.1.0"

__all__ = [
    "CapacityError",
    "ContactModel",
    "ContactReduction",
    "DeviceError",
    "Features",
    "InputError",
    "Material",
    "MeshError",
    "NormalForce",
    "SceneBuilder",
    "SdfGrid",
    "SdfSampler",
    "SdfdemError",
    "Shape",
    "SimulationError",
    "Simulator",
]
