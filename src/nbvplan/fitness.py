"""The paper's two fitness functions and the incremental state they read.

Visibility fitness  J_v(C) = sum_i alpha_i w_i(C),  alpha_i = (1 - tanh(s (m_i - t))) / 2
  w_i(C): 1 when the candidate C sees vertex i; m_i: how many placed cameras see vertex i;
  t = 3 and s = 1 are the paper's threshold and slope.

Geometry fitness (D-optimal)  J_d(C) = sum_i log det(I_i + w_i(C) A_Ci^T A_Ci + eps Id)
  I_i = sum over placed cameras k that see i of A_ki^T A_ki, with A_ki the 2x3 Jacobian of the
  projection (pixels per metre). The paper maximises prod_i det(I_i + ...), which is zero while
  any vertex is seen by fewer than two cameras; the log of the product with a small prior
  ``eps`` (in px^2/m^2) is our one deviation. With the default eps = 1 an unseen vertex
  contributes log det(Id) = 0.

Lost-person prior (:mod:`nbvplan.prior`): per-vertex weights w_i (mean 1 over the region),
discounted by how often the vertex was already seen (:class:`PriorDiscount`):

- ``detection`` (the default; search theory, Koopman): a view that sees a vertex finds a person
  lying there with probability p (``p_view``, the probability-of-detection model of
  :mod:`nbvplan.segments`), so after m_i views the person is still undetected there with
  probability (1 - p)^m_i and a new view's expected gain in probability of success is
  sum_{i seen} P_i (1 - p)^m_i p. J_v = sum_i w_i (1 - p)^m_i w_i(C) (the constant p dropped):
  alpha(m) is replaced by (1 - p)^m. J_d weights each vertex's log-det gain by the same
  w_i (1 - p)^m_i: geometry is worth as much as the probability still to be found there.
- ``alpha``: J_v = sum_i w_i alpha_i w_i(C), J_d = sum_i w_i (log-det gain): the paper's alpha
  with the prior as a plain factor (it re-views the likely area: alpha(1) = 0.98).

Without a prior both are the paper's criteria. J_d of the placed views (``total_log_det``) is
the sum of the gains each placed view scored, so a placed view's score is the next baseline.
:class:`CoverageState` is the one place that forms these weights, for the exact scores, the
depth-table kernels (:mod:`nbvplan.table_scoring`) and every re-scoring alike.

Both states are updated in place when a view is placed, never recomputed from all cameras.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera
from nbvplan.checks import check_choice, check_number
from nbvplan.errors import InputError
from nbvplan.segments import DEFAULT_P_VIEW

FITNESS_KINDS = ("visibility", "geometry")
PRIOR_DISCOUNTS = ("detection", "alpha")
"""How a prior-weighted vertex's term shrinks with the views that already saw it."""


@dataclass(frozen=True)
class VisibilityWeights:
    """The weight alpha(m) of a vertex already seen by m cameras."""

    threshold: float = 3.0
    """m at which alpha = 1/2 (the paper: 3)."""
    slope: float = 1.0
    """Steepness of the tanh step (the paper: 1)."""

    def __post_init__(self) -> None:
        if not math.isfinite(self.threshold):
            raise InputError("", "threshold", "must be finite")
        if not (math.isfinite(self.slope) and self.slope > 0):
            raise InputError("", "slope", "must be finite and > 0")

    def alpha(self, view_counts: np.ndarray) -> np.ndarray:
        """(N,) float64 weights in (0, 1) for (N,) view counts."""
        return (1.0 - np.tanh(self.slope * (np.asarray(view_counts, dtype=np.float64)
                                            - self.threshold))) / 2.0


@dataclass(frozen=True)
class PriorDiscount:
    """How a vertex's prior weight w_i is discounted by the m_i views that already saw it
    (only with a lost-person prior; see the module docstring)."""

    kind: str = "detection"
    """``detection``: w_i (1 - p_view)^m_i on J_v's and J_d's terms; ``alpha``: w_i alpha(m_i)
    on J_v's, w_i on J_d's."""
    p_view: float = DEFAULT_P_VIEW
    """Probability that one view seeing a vertex detects a person there (``detection``): the
    POD model of :func:`nbvplan.segments.probability_of_detection`."""

    def __post_init__(self) -> None:
        check_choice("prior_discount", self.kind, PRIOR_DISCOUNTS)
        object.__setattr__(self, "p_view", check_number("p_view", self.p_view, 0.0, 1.0,
                                                        low_open=True))

    def undetected(self, view_counts: np.ndarray) -> np.ndarray:
        """(N,) float64 (1 - p_view)^m: the chance a person at a vertex seen m times is still
        undetected."""
        return (1.0 - self.p_view) ** np.asarray(view_counts, dtype=np.float64)


@dataclass(frozen=True)
class GeometryPrior:
    """The prior added to every information matrix before its log-determinant."""

    eps: float = 1.0
    """Isotropic prior information in px^2/m^2; small against a view's (f/z)^2 of ~100."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.eps) and self.eps > 0):
            raise InputError("", "eps", "must be finite and > 0")


def information_terms(camera: Camera, points_w: np.ndarray) -> np.ndarray:
    """A^T A for each point seen by ``camera``, packed as the 6 unique entries.

    With camera-frame point (x', y', z'), a = x'/z', b = y'/z', s = f/z' and R's rows r0, r1, r2,
    ``A^T A = s^2 [r0 r0^T + r1 r1^T - a (r0 r2^T + r2 r0^T) - b (r1 r2^T + r2 r1^T)
    + (a^2 + b^2) r2 r2^T]``: four fixed matrices per camera, weighted per point, one small
    matrix product instead of forming each 2x3 Jacobian.

    Parameters
    ----------
    points_w : (V, 3) float, metres, world frame; points in front of the camera

    Returns
    -------
    (V, 6) float64, px^2/m^2, entries (xx, xy, xz, yy, yz, zz) of the symmetric 3x3 matrix.
    """
    rotation = camera.rotation_cam_from_world
    points_c = (np.asarray(points_w, dtype=np.float64) - camera.center_w) @ rotation.T
    inv_z = 1.0 / points_c[:, 2]
    a = points_c[:, 0] * inv_z
    b = points_c[:, 1] * inv_z
    s2 = (camera.intrinsics.focal_px * inv_z) ** 2
    weights = np.column_stack([s2, -a * s2, -b * s2, (a * a + b * b) * s2])
    return weights @ _basis_matrices(rotation)


_PACKED = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _basis_matrices(rotation: np.ndarray) -> np.ndarray:
    """(4, 6) packed r0r0'+r1r1', r0r2'+r2r0', r1r2'+r2r1', r2r2' for one camera rotation."""
    r0, r1, r2 = rotation
    mats = (np.outer(r0, r0) + np.outer(r1, r1), np.outer(r0, r2) + np.outer(r2, r0),
            np.outer(r1, r2) + np.outer(r2, r1), np.outer(r2, r2))
    return np.array([[m[i, j] for i, j in _PACKED] for m in mats])


def log_det_packed(packed: np.ndarray, eps: float) -> np.ndarray:
    """log det(M + eps Id) for (V, 6) packed symmetric 3x3 matrices M (closed form)."""
    xx, xy, xz, yy, yz, zz = (packed[:, j] for j in range(6))
    xx, yy, zz = xx + eps, yy + eps, zz + eps
    det = xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz)
    # The matrix is positive definite (a PSD sum plus eps Id); the clamp only guards rounding.
    return np.log(np.maximum(det, np.finfo(np.float64).tiny))


class CoverageState:
    """Per-vertex view counts m_i and information matrices I_i of the cameras placed so far.

    Parameters
    ----------
    points_w : (N, 3) float, metres: the vertices the fitness is summed over
    weights, prior : the fitness parameters
    vertex_weight : (N,) float >= 0, optional: the lost-person prior's weight w_i of each
        vertex (:func:`nbvplan.prior.vertex_weights`), multiplying its J_v and J_d terms;
        None: every vertex weighs 1
    discount : how the prior's weights shrink with the views that saw a vertex (with
        ``vertex_weight`` only; the default :class:`PriorDiscount`: detection)
    """

    def __init__(self, points_w: np.ndarray, weights: VisibilityWeights | None = None,
                 prior: GeometryPrior | None = None, vertex_weight: np.ndarray | None = None,
                 discount: PriorDiscount | None = None):
        self.points_w = np.asarray(points_w, dtype=np.float64)
        self.weights = weights or VisibilityWeights()
        self.prior = prior or GeometryPrior()
        self.discount = discount or PriorDiscount()
        n = len(self.points_w)
        self.vertex_weight = None
        """(N,) float64 w_i, or None (all 1: the sums are then taken without it, as before)."""
        if vertex_weight is not None:
            vertex_weight = np.asarray(vertex_weight, dtype=np.float64)
            if vertex_weight.shape != (n,) or not np.isfinite(vertex_weight).all() \
                    or (vertex_weight < 0).any():
                raise InputError("", "vertex_weight", f"must be {n} finite weights >= 0")
            self.vertex_weight = vertex_weight
        self._detection = vertex_weight is not None and self.discount.kind == "detection"
        # The kernels always multiply; by 1.0 (exact) without a prior.
        self._kernel_weight = (np.ones(n) if vertex_weight is None else self.vertex_weight)
        self.view_counts = np.zeros(n, dtype=np.int64)
        """(N,) int64: m_i."""
        self.information = np.zeros((n, 6), dtype=np.float64)
        """(N, 6) float64 packed I_i, px^2/m^2."""
        self.alpha = self._discount(self.view_counts)
        """(N,) float64, kept current: J_v's discount of each vertex, alpha(m_i), or
        (1 - p_view)^m_i with a prior and the detection discount."""
        self.gain_weight = self._kernel_weight * self._gain_discount(self.view_counts)
        """(N,) float64, kept current: what multiplies each vertex's log-det gain in J_d: 1
        without a prior, w_i (alpha discount), w_i (1 - p_view)^m_i (detection)."""
        self.log_det = np.zeros(n, dtype=np.float64) + 3.0 * math.log(self.prior.eps)
        """(N,) float64: log det(I_i + eps Id), kept current."""
        self.total_log_det = self._weighted_sum(self.log_det, self.gain_weight)
        """J_d of the placed views: sum_i w_i log det(I_i + eps Id) at the start, plus each
        placed view's weighted gains (the same sum, but under the detection discount)."""

    def _discount(self, view_counts: np.ndarray) -> np.ndarray:
        """J_v's per-vertex discount of ``view_counts``: the one place it is formed."""
        if self._detection:
            return self.discount.undetected(view_counts)
        return self.weights.alpha(view_counts)

    def _gain_discount(self, view_counts: np.ndarray) -> np.ndarray | float:
        """J_d's per-vertex discount of the prior weight: (1 - p)^m (detection), else 1."""
        return self.discount.undetected(view_counts) if self._detection else 1.0

    def add_view(self, camera: Camera, visible: np.ndarray) -> None:
        """Place ``camera``, which sees the vertices ``visible`` ((V,) int indices)."""
        visible = np.asarray(visible, dtype=np.int64)
        self.view_counts[visible] += 1
        self.alpha[visible] = self._discount(self.view_counts[visible])
        self.information[visible] += information_terms(camera, self.points_w[visible])
        new_log_det = log_det_packed(self.information[visible], self.prior.eps)
        # The gains count with the weights they were scored with (before this view).
        self.total_log_det += self._weighted_sum(new_log_det - self.log_det[visible],
                                                 self.gain_weight[visible])
        self.log_det[visible] = new_log_det
        self.gain_weight[visible] = (self._kernel_weight[visible]
                                     * self._gain_discount(self.view_counts[visible]))

    def _weighted_sum(self, terms: np.ndarray, prior: np.ndarray | None,
                      weights: np.ndarray | None = None) -> float:
        """sum_k prior[k] terms[k] (times ``weights[k]``, visibility probabilities, where
        given); ``prior`` None without a prior (the sum then taken as before)."""
        if self.vertex_weight is not None:
            weights = prior if weights is None else prior * weights
        if weights is None:
            return float(terms.sum())
        return float(terms @ weights)

    def visibility_fitness(self, visible: np.ndarray, weights: np.ndarray | None = None
                           ) -> float:
        """J_v of a candidate that sees ``visible``.

        ``weights`` ((V,) in [0, 1]) are visibility probabilities where visibility is only
        estimated (the depth table); None means every listed vertex is seen.
        """
        return self._weighted_sum(self.alpha[visible], self._kernel_weight[visible], weights)

    def geometry_fitness(self, camera: Camera, visible: np.ndarray,
                         weights: np.ndarray | None = None) -> float:
        """J_d of placing ``camera`` (which sees ``visible``) on top of the placed views.

        With ``weights``, each vertex's gain in log det counts with its visibility probability.
        """
        if len(visible) == 0:
            return self.total_log_det
        gained = log_det_packed(self.information[visible]
                                + information_terms(camera, self.points_w[visible]),
                                self.prior.eps) - self.log_det[visible]
        return self.total_log_det + self._weighted_sum(gained, self.gain_weight[visible],
                                                       weights)

    def term_weight(self, kind: str) -> np.ndarray:
        """(N,) float64 what multiplies each vertex's term of ``kind`` besides J_v's discount
        ``alpha``, as the depth-table kernels take it (:mod:`nbvplan.table_scoring`): w_i for
        J_v (1 without a prior), ``gain_weight`` for J_d."""
        return self._kernel_weight if kind == "visibility" else self.gain_weight

    def baseline(self, kind: str) -> float:
        """The fitness of a candidate that sees nothing: 0 for J_v, the placed views' J_d."""
        return self.total_log_det if kind == "geometry" else 0.0

    def fitness(self, kind: str, camera: Camera, visible: np.ndarray,
                weights: np.ndarray | None = None) -> float:
        """J_v (``kind="visibility"``) or J_d (``kind="geometry"``) of a candidate."""
        if kind == "visibility":
            return self.visibility_fitness(visible, weights)
        if kind == "geometry":
            return self.geometry_fitness(camera, visible, weights)
        raise InputError("", "fitness", f"must be one of {', '.join(FITNESS_KINDS)}, got {kind!r}")
