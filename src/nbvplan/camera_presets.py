"""The cameras of the common search-and-rescue drones, as pinhole intrinsics.

Image sizes and fields of view are the manufacturers' published specifications (DJI's product
"Specs" pages for each aircraft or payload, as listed per preset). DJI states a *diagonal* field
of view; :meth:`CameraPreset.intrinsics` converts it to the horizontal one for the sensor's
aspect ratio: ``tan(h / 2) = tan(d / 2) * w / sqrt(w^2 + h^2)`` for an image ``w`` x ``h``
pixels (square pixels, no distortion).

The thermal cameras are 640 x 512 microbolometers. The simulator renders the same geometry
for them as for a visible camera (no heat model is simulated): what a preset changes there is
the image size and the field of view, hence how many pixels a person covers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from nbvplan.camera import Intrinsics
from nbvplan.checks import check_integer, check_number
from nbvplan.errors import InputError


@dataclass(frozen=True)
class CameraPreset:
    """One camera of one drone or payload, as its maker specifies it."""

    name: str
    """What ``--camera`` takes, e.g. ``m30t-thermal``."""
    description: str
    width_px: int
    height_px: int
    diagonal_fov_deg: float
    """Diagonal field of view, degrees, as published."""
    source: str
    """Where the numbers come from."""
    thermal: bool = False

    def __post_init__(self) -> None:
        check_integer("width_px", self.width_px, 1)
        check_integer("height_px", self.height_px, 1)
        check_number("diagonal_fov_deg", self.diagonal_fov_deg, 0.0, 180.0, low_open=True,
                     high_open=True)

    @property
    def horizontal_fov_deg(self) -> float:
        """The horizontal field of view of the full image, degrees."""
        w, h = self.width_px, self.height_px
        half = math.atan(math.tan(math.radians(self.diagonal_fov_deg) / 2.0) * w
                         / math.hypot(w, h))
        return math.degrees(2.0 * half)

    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_hfov(self.width_px, self.height_px, self.horizontal_fov_deg)


_M3E = "DJI Mavic 3 Enterprise specs: wide camera 4/3 CMOS, 5280 x 3956, FOV 84 deg"
_M3T = "DJI Mavic 3 Thermal specs: wide 1/2 in CMOS 48 MP (8000 x 6000), FOV 84 deg; thermal " \
       "640 x 512, DFOV 61 deg"
_M30T = "DJI Matrice 30 series specs: wide 1/2 in CMOS 12 MP (4000 x 3000), DFOV 84 deg; " \
        "thermal 640 x 512, DFOV 61 deg"
_H20T = "DJI Zenmuse H20T specs (on the Matrice 300 RTK and 350 RTK): wide 1/2.3 in CMOS 12 MP " \
        "(4056 x 3040), DFOV 82.9 deg; thermal 640 x 512, DFOV 40.6 deg"

PRESETS: dict[str, CameraPreset] = {p.name: p for p in (
    CameraPreset("m3e-wide", "Mavic 3 Enterprise, wide camera", 5280, 3956, 84.0, _M3E),
    CameraPreset("m3t-wide", "Mavic 3 Thermal, wide camera", 8000, 6000, 84.0, _M3T),
    CameraPreset("m3t-thermal", "Mavic 3 Thermal, thermal camera", 640, 512, 61.0, _M3T,
                 thermal=True),
    CameraPreset("m30t-wide", "Matrice 30T, wide camera", 4000, 3000, 84.0, _M30T),
    CameraPreset("m30t-thermal", "Matrice 30T, thermal camera", 640, 512, 61.0, _M30T,
                 thermal=True),
    CameraPreset("h20t-wide", "Matrice 300/350 RTK with Zenmuse H20T, wide camera", 4056, 3040,
                 82.9, _H20T),
    CameraPreset("h20t-thermal", "Matrice 300/350 RTK with Zenmuse H20T, thermal camera", 640,
                 512, 40.6, _H20T, thermal=True),
)}
"""Every preset by name."""


def camera_preset(name: str) -> CameraPreset:
    """The preset called ``name``; InputError naming the choices otherwise."""
    preset = PRESETS.get(name)
    if preset is None:
        raise InputError("", "camera", f"unknown camera {name!r}; choose from "
                         f"{', '.join(PRESETS)} (nbvplan cameras presets lists them)")
    return preset
