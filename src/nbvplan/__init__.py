"""nbvplan: next-best-view planning for seeing the ground under a forest canopy.

The numerical core (camera, scene, visibility, fitness, optimize, planner, sim) takes arrays
and dataclasses and never touches files; ``nbvplan.io``, ``nbvplan.report`` and
``nbvplan.cli`` are thin adapters around it.
"""

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError

__all__ = ["Camera", "Intrinsics", "InputError"]
__version__ = "0.1.0"
