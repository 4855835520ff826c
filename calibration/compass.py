"""Hard- and soft-iron calibration of the compass from a 360-degree turn.

The paper calibrates the HMR3300 with a full level turn before every drive.
Recorded in magnetometer mode (``*M``: X, Y, Z counts, the device's user
offsets already applied; records.MagneticField), the horizontal X/Y points of
a level turn lie on an ellipse: its centre is the hard-iron offset, its
shape the soft-iron distortion.  :func:`fit_ellipse` fits the general conic
``A x^2 + B xy + C y^2 + D x + E y = 1`` by least squares and returns the
map that turns the ellipse into a circle of the mean field radius::

    corrected = W @ (raw - centre)

Residuals are reported as the radial misfit of the corrected points (counts
and relative), and as the equivalent heading error
(radial misfit / radius, rad) - the number to compare with the HMR3300's 1
degree accuracy.

Heading from corrected horizontal counts, forward-right-down axes:
``heading = atan2(-y, x)`` from magnetic north, clockwise.  Add the
declination (east positive, :mod:`calibration.declination`) for true north.

The device's own hard-iron routine: the HMR3300 has one (datasheet front
page) but its start/end commands are unconfirmed in our references
(`*C`/`*E` are a guess), so this module does not send them; fit offline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration.prepare import ModelInputError

FloatArray = NDArray[np.float64]

MIN_POINTS = 8
MIN_COVERAGE_RAD = math.radians(300)  # a "360 degree" turn must really go round
# the HMR3300 is good to 1 degree; a radial misfit worth 5 degrees of heading means
# the points are not a circle well above the noise (a unit that did not turn)
MAX_HEADING_RESIDUAL_RAD = math.radians(5.0)


@dataclass(frozen=True, slots=True)
class CompassCalibration:
    centre: FloatArray  # hard-iron offset (x, y), counts
    soft_iron: FloatArray  # 2x2 W: corrected = W (raw - centre)
    radius: float  # mean horizontal field magnitude after correction, counts
    residual_rms: float  # radial misfit, counts
    residual_max: float
    heading_residual_rms_rad: float
    heading_residual_max_rad: float
    points: int
    coverage_rad: float  # how much of the circle the turn covered

    def correct(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        raw = np.vstack(
            [np.asarray(x, float) - self.centre[0], np.asarray(y, float) - self.centre[1]]
        )
        out = self.soft_iron @ raw
        return out[0], out[1]

    def heading(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Magnetic heading (rad, 0..2 pi) from raw horizontal counts."""
        cx, cy = self.correct(x, y)
        return np.asarray(np.mod(np.arctan2(-cy, cx), 2 * math.pi), dtype=np.float64)

    def to_json(self) -> dict[str, object]:
        return {
            "hard_iron": [float(v) for v in self.centre],
            "soft_iron": [[float(v) for v in row] for row in self.soft_iron],
            "radius_counts": self.radius,
            "residual_rms_counts": self.residual_rms,
            "residual_max_counts": self.residual_max,
            "heading_residual_rms_deg": math.degrees(self.heading_residual_rms_rad),
            "heading_residual_max_deg": math.degrees(self.heading_residual_max_rad),
            "points": self.points,
            "coverage_deg": math.degrees(self.coverage_rad),
        }


def _coverage(angles: FloatArray) -> float:
    """Angular span covered: 2 pi minus the largest gap between sorted angles."""
    a = np.sort(np.mod(angles, 2 * math.pi))
    gaps = np.diff(np.concatenate([a, [a[0] + 2 * math.pi]]))
    return float(2 * math.pi - gaps.max())


def fit_ellipse(x: FloatArray, y: FloatArray) -> CompassCalibration:
    """Hard/soft-iron calibration from the horizontal counts of a level turn."""
    px = np.asarray(x, dtype=np.float64)
    py = np.asarray(y, dtype=np.float64)
    if px.shape != py.shape or px.ndim != 1:
        raise ModelInputError("compass: x and y must be 1-D and the same length")
    if px.size < MIN_POINTS:
        raise ModelInputError(f"compass: {px.size} points, need >= {MIN_POINTS}")
    if not (np.all(np.isfinite(px)) and np.all(np.isfinite(py))):
        raise ModelInputError("compass: NaN or infinite counts")
    # centre and scale first, for a well-conditioned conic fit
    mx, my = px.mean(), py.mean()
    scale = float(np.hypot(px - mx, py - my).mean())
    if scale == 0:
        raise ModelInputError("compass: all points are the same; the unit did not turn")
    u, v = (px - mx) / scale, (py - my) / scale
    design = np.column_stack([u * u, u * v, v * v, u, v])
    coef, *_ = np.linalg.lstsq(design, np.ones_like(u), rcond=None)
    a, b, c, d, e = coef
    q = np.array([[a, b / 2], [b / 2, c]])
    if np.linalg.det(q) <= 0 or a <= 0:
        raise ModelInputError(
            "compass: the points do not lie on an ellipse (turn incomplete, or not level?)"
        )
    centre_u = np.linalg.solve(2 * q, -np.array([d, e]))
    k = 1.0 + float(centre_u @ q @ centre_u)  # (p - c)^T Q (p - c) = k
    # W maps the ellipse to a circle: W^T W proportional to Q, W symmetric (no rotation added)
    evals, evecs = np.linalg.eigh(q / k)
    w_unit = evecs @ np.diag(np.sqrt(evals)) @ evecs.T  # maps ellipse to the unit circle
    centre = np.array([mx, my]) + scale * centre_u
    radius = scale * float(np.sqrt(1.0 / evals).prod() ** 0.5)  # keep the area's radius
    w = w_unit * radius / scale
    raw = np.vstack([px - centre[0], py - centre[1]])
    corrected = w @ raw
    r = np.hypot(corrected[0], corrected[1])
    misfit = r - radius
    heading_rms = float(np.sqrt(np.mean((misfit / radius) ** 2)))
    if heading_rms > MAX_HEADING_RESIDUAL_RAD:
        raise ModelInputError(
            f"compass: the points scatter by {heading_rms * 100:.0f} % of the fitted radius "
            f"({radius:.3g} counts; ~{math.degrees(heading_rms):.0f} deg of heading, limit "
            f"{math.degrees(MAX_HEADING_RESIDUAL_RAD):.0f}): the field circle is not well above "
            "the noise; did the unit turn a level circle?"
        )
    coverage = _coverage(np.arctan2(corrected[1], corrected[0]))
    if coverage < MIN_COVERAGE_RAD:
        raise ModelInputError(
            f"compass: the turn covers {math.degrees(coverage):.0f} degrees; "
            "turn a full circle (>= 300 degrees) for a trustworthy fit"
        )
    return CompassCalibration(
        centre=centre,
        soft_iron=w,
        radius=radius,
        residual_rms=float(np.sqrt(np.mean(misfit**2))),
        residual_max=float(np.abs(misfit).max()),
        heading_residual_rms_rad=heading_rms,
        heading_residual_max_rad=float(np.abs(misfit / radius).max()),
        points=px.size,
        coverage_rad=coverage,
    )
