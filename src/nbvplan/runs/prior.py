"""``--prior`` and ``--prior-rings`` of ``plan`` and ``select``: the lost-person prior as a
density per scene vertex, checked before anything is written, and how the plan records it."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nbvplan.checks import check_choice
from nbvplan.errors import InputError
from nbvplan.fitness import PRIOR_DISCOUNTS, PriorDiscount
from nbvplan.io.checkpoint import FILE, UNUSED
from nbvplan.io.frames import MeshFrame
from nbvplan.io.prior import IPP_PREFIX, ipp_in_frame, parse_ipp, read_prior_raster
from nbvplan.prior import RingPrior, check_rings, vertex_weights
from nbvplan.roi import roi_vertex_ids
from nbvplan.scene import Scene

NO_PRIOR_FRAME = ("needs the mesh frame's geography: give `origin` LAT,LON,ALT (local ENU) or "
                  "`crs` EPSG:XXXX [`offset_m` X,Y] (or a camera file that records its frame)")


@dataclass(frozen=True)
class PriorOptions:
    """Where the lost person most likely is; the defaults (None) plan without a prior."""

    prior: str | None = None
    """``ipp:LAT,LON`` (WGS84 degrees: rings about the initial planning point) or the path of
    a probability raster (GeoTIFF, any CRS)."""
    prior_rings_m: tuple[float, float, float, float] | None = None
    """(r25, r50, r75, r95) metres from the IPP within which 25, 50, 75 and 95 % of subjects
    of the person's category are found (lost-person behaviour statistics); needed with
    ``ipp:``, refused otherwise."""
    discount: str = "detection"
    """How a vertex's prior weight shrinks with the views that saw it
    (:data:`~nbvplan.fitness.PRIOR_DISCOUNTS`; ``detection`` with the segment table's
    ``p_view``, see :meth:`planner_discount`)."""

    def __post_init__(self) -> None:
        check_choice("prior_discount", self.discount, PRIOR_DISCOUNTS)
        if self.prior is None:
            if self.prior_rings_m is not None:
                raise InputError("", "prior_rings_m", "rings are about an initial planning "
                                 "point: give `prior` ipp:LAT,LON too")
            return
        if not isinstance(self.prior, str) or not self.prior.strip():
            raise InputError("", "prior", "give ipp:LAT,LON or a raster file")
        if self.is_ipp:
            parse_ipp(self.prior)
            if self.prior_rings_m is None:
                raise InputError("", "prior_rings_m", "ipp: needs the distance rings of the "
                                 "person's category: `prior_rings_m` R25,R50,R75,R95 (metres; "
                                 "from lost-person behaviour statistics)")
            object.__setattr__(self, "prior_rings_m", check_rings(self.prior_rings_m))
        elif self.prior_rings_m is not None:
            raise InputError("", "prior_rings_m", "rings are for `prior` ipp:LAT,LON, not for "
                             "a raster")

    @property
    def is_ipp(self) -> bool:
        return self.prior is not None and self.prior.strip().lower().startswith(IPP_PREFIX)

    @property
    def weighs_by_p_view(self) -> bool:
        """Whether the POD model's ``p_view`` changes the plan: with a prior discounted by
        ``detection`` only."""
        return self.prior is not None and self.discount == "detection"

    def fingerprint_values(self) -> dict[str, object]:
        """What the resume fingerprint holds instead (:func:`~nbvplan.io.checkpoint.
        options_record`): the IPP as its parsed point (however typed), a raster by its bytes
        (an input file), not its name; no discount without a prior."""
        if self.prior is None:
            return {"discount": UNUSED}
        if self.is_ipp:
            lat, lon = parse_ipp(self.prior)
            return {"prior": {"ipp_deg": [lat, lon]}}
        return {"prior": FILE}

    @property
    def raster(self) -> Path | None:
        """The raster's path, for a raster prior."""
        return Path(self.prior) if self.prior is not None and not self.is_ipp else None

    def input_files(self) -> list[Path]:
        """The files the prior reads (their bytes go into the resume fingerprint, as the
        options do)."""
        return [self.raster] if self.raster is not None else []

    def planner_discount(self, p_view: float) -> PriorDiscount:
        """The planner's discount, ``p_view`` being the POD model's (``--p-view``)."""
        return PriorDiscount(self.discount, p_view)

    def _discount_record(self, p_view: float) -> dict:
        return ({"discount": "detection", "p_view": float(p_view)}
                if self.discount == "detection" else {"discount": self.discount})

    def record(self, p_view: float) -> dict | None:
        """What plan.json says about the prior (an extra key of each planned view)."""
        if self.prior is None:
            return None
        discount = self._discount_record(p_view)
        if self.is_ipp:
            lat, lon = parse_ipp(self.prior)
            return {"kind": "ipp rings", "lat_deg": lat, "lon_deg": lon,
                    "rings_m": list(self.prior_rings_m), **discount}
        digest = hashlib.sha256(self.raster.read_bytes()).hexdigest()
        return {"kind": "raster", "file": self.raster.name, "sha256": digest, **discount}

    def densities(self, scene: Scene, frame: MeshFrame | None, roi: str) -> np.ndarray | None:
        """(V,) the prior's density at each of ``scene``'s vertices (None without a prior),
        checked to weigh some vertex of the region ``roi`` (InputError naming the prior)."""
        if self.prior is None:
            return None
        source, field = ("", "prior") if self.is_ipp else (str(self.raster), "")
        if frame is None:
            raise InputError(source, field, NO_PRIOR_FRAME)
        if self.is_ipp:
            centre = ipp_in_frame(*parse_ipp(self.prior), frame)
            density = RingPrior(centre, self.prior_rings_m).density(scene.vertices_m)
        else:
            density = read_prior_raster(self.raster, frame, scene.vertices_m)
        try:
            vertex_weights(density[roi_vertex_ids(scene, roi)], source)
        except InputError as error:
            raise InputError(source, field, f"{error.message} (the mesh frame is "
                             f"{frame.describe()})") from None
        return density
