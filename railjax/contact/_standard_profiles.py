"""Standard profiles: the S1002 wheel (EN 13715) and the UIC60 / 60E1 rail head.

??? cite "References"

    EN 13715:2006+A1:2010, *Railway applications - Wheelsets and bogies - Wheels - Tread
    profile*, CEN (S1002 piecewise definition, coefficients as coded in DLR's `s1002` routine
    by H. Netter).

    EN 13674-1:2011, *Railway applications - Track - Rail - Part 1: Vignole railway rails
    46 kg/m and above*, CEN (60E1 head: R300 / R80 / R13 arcs and a 1:20 gauge face).
"""

import numpy as np

from ._profile import Profile

# Knot spacing of the standard profiles (m). The sections meet with jumps in curvature, which a
# spline on a uniform grid rounds off over about one knot; on the 70 degree flank a 0.1 mm
# spacing overshoots the flank angle by 0.08 deg, 0.025 mm by less than 0.01 deg.
_STEP = 2.5e-5

# EN 13715 S1002 coefficients, s and F in millimetres (see ../shared/data/profiles.md).
_A = dict(AA=1.364323640, BA=0.066666667)
_B = (3.358537058e-2, 1.565681624e-3, 2.810427944e-5, 5.844240864e-8, 1.562379023e-8,
      5.309217349e-15, 5.957839843e-12, 2.646656573e-13)
_C = (4.320221063e3, 1.038384026e3, 1.065501873e2, 6.051367875, 2.054332446e-1,
      4.169739389e-3, 4.687195829e-5, 2.252755540e-7)
_BOUNDS = (60.0, 32.15796, -26.0, -35.0, -38.426669071, -39.764473993, -49.662510381,
           -62.764705882, -70.0)


def s1002_function(s):
    """EN 13715 S1002 tread function F(s) (mm, positive towards the rail) at s (mm)."""
    s = np.asarray(s, dtype=float)
    bb, cb, db, eb, fb, gb, hb, ib = _B
    sec_a = _A["AA"] - _A["BA"] * s
    sec_b = (-bb * s + cb * s**2 - db * s**3 + eb * s**4 - fb * s**5 + gb * s**6 - hb * s**7
             + ib * s**8)
    sec_c = -sum(c * s**k for k, c in enumerate(_C))

    def arc(a0, radius, centre, sign):
        return a0 + sign * np.sqrt(np.maximum(radius**2 - (s + centre) ** 2, 0.0))

    sec_d = arc(16.446, 13.0, 26.210665, -1.0)
    sec_e = -93.576667419 - 2.747477419 * s
    sec_f = arc(8.834924130, 20.0, 58.558326413, 1.0)
    sec_g = arc(16.0, 12.0, 55.0, 1.0)
    sec_h = arc(9.519259302, 20.5, 49.5, 1.0)
    sections = (sec_a, sec_b, sec_c, sec_d, sec_e, sec_f, sec_g, sec_h)
    out = np.full_like(s, np.nan)
    for k, sec in enumerate(sections):
        upper, lower = _BOUNDS[k], _BOUNDS[k + 1]
        mask = (s <= upper) & (s >= lower) & np.isnan(out)
        out = np.where(mask, sec, out)
    return out


def s1002(*, y_min: float = -0.069, y_max: float = 0.060) -> Profile:
    """The S1002 wheel profile of EN 13715, built from its piecewise definition.

    Lateral coordinate `y = s / 1000` (m), 0 at the tape circle (70 mm from the flange back),
    flange at `y < 0`; height `z = -F(s) / 1000` (m, up), so the flange tip is at
    `z(-0.055) = -0.028` (flange height 28 mm). The flange back (s = -70 mm) has a vertical
    tangent, so the profile stops at `y_min = -69 mm` by default; that part of the flange never
    touches the rail.

    **Arguments:**

    - `y_min`, `y_max`: lateral extent (m), within [-0.070, 0.060].

    **Returns:**

    A wheel `Profile`.
    """
    if not (-0.070 < y_min < y_max <= 0.060):
        raise ValueError(f"s1002: need -0.070 < y_min < y_max <= 0.060, got {y_min}, {y_max}")
    return Profile.from_function(lambda y: -s1002_function(1000.0 * y) / 1000.0, y_min, y_max,
                                 kind="wheel", step=_STEP)


# 60E1 head arcs (mm), right half (y >= 0), z = 0 at the crown; ../shared/data/profiles.md.
_R_CROWN, _R_MID, _R_CORNER = 300.0, 80.0, 13.0
_C_MID = np.array([7.70, -80.14])
_C_CORNER = np.array([23.02, -14.91])
_FACE_SLOPE = 20.0  # gauge face inclination 1:20 (horizontal : vertical)


def _uic60_outline(depth: float, n: int = 4000):
    """Dense (y, z) points (mm) along the right half of the head, crown to `depth` below it."""
    # Tangent points between consecutive arcs lie on the lines joining their centres. The
    # published centres are rounded to 0.01 mm, which leaves gaps of about 5 um between the
    # arcs; each centre is moved along the joining line (by < 0.01 mm) to make them tangent.
    c_crown = np.array([0.0, -_R_CROWN])
    u1 = (_C_MID - c_crown) / np.linalg.norm(_C_MID - c_crown)
    c_mid = c_crown + (_R_CROWN - _R_MID) * u1
    u2 = (_C_CORNER - c_mid) / np.linalg.norm(_C_CORNER - c_mid)
    c_corner = c_mid + (_R_MID - _R_CORNER) * u2
    u3 = np.array([1.0, 1.0 / _FACE_SLOPE]) / np.hypot(1.0, 1.0 / _FACE_SLOPE)
    ang = [np.arctan2(u[0], u[1]) for u in (np.array([0.0, 1.0]), u1, u2, u3)]
    pieces = []
    for (centre, radius), a0, a1 in zip(
        ((c_crown, _R_CROWN), (c_mid, _R_MID), (c_corner, _R_CORNER)), ang[:-1], ang[1:]
    ):
        t = np.linspace(a0, a1, n)[1:]
        pieces.append(np.stack([centre[0] + radius * np.sin(t), centre[1] + radius * np.cos(t)], 1))
    pieces.insert(0, np.zeros((1, 2)))
    start = pieces[-1][-1]
    zf = np.linspace(start[1], -depth, n // 4)[1:]
    pieces.append(np.stack([start[0] + (start[1] - zf) / _FACE_SLOPE, zf], 1))
    return np.concatenate(pieces)


def uic60(inclination: float = 1.0 / 40.0, *, max_angle: float = np.deg2rad(85.0)) -> Profile:
    """The UIC60 (60E1) rail head from its arcs, inclined towards the track centre.

    The head is R300 (crown, |y| <= 10.5 mm), R80, R13 and a 1:20 gauge face (EN 13674-1),
    72 mm wide at 14 mm below the crown. The rail is rotated by `atan(inclination)` about the
    crown so that its top faces the track centre (1/40 in most of Europe, 1/20 in Germany); in
    the profile's outward axes the crown then rises outwards with slope `inclination`. Both
    sides are cut where the surface gets steeper than `max_angle` from the horizontal, which
    keeps z(y) single valued and well conditioned; no S1002 flange (70 degree flank) reaches
    that far down.

    **Arguments:**

    - `inclination`: rail cant as a slope (dimensionless, 0 <= inclination <= 0.1).
    - `max_angle`: steepest surface angle kept (rad).

    **Returns:**

    A rail `Profile` (y outwards, gauge face at y < 0, z up, crown point at the origin).
    """
    if not (0.0 <= inclination <= 0.1):
        raise ValueError(f"uic60: inclination must be in [0, 0.1], got {inclination}")
    half = _uic60_outline(depth=40.0)
    pts = np.concatenate([half[::-1] * np.array([-1.0, 1.0]), half[1:]]) / 1000.0
    alpha = np.arctan(inclination)
    ca, sa = np.cos(alpha), np.sin(alpha)
    y = ca * pts[:, 0] - sa * pts[:, 1]
    z = sa * pts[:, 0] + ca * pts[:, 1]
    # Keep the contiguous stretch around the crown where the tangent is flatter than max_angle.
    tangent = np.arctan2(np.gradient(z), np.gradient(y))
    ok = np.abs(tangent) <= max_angle
    top = int(np.argmax(z))
    lo = top
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = top
    while hi < len(y) - 1 and ok[hi + 1]:
        hi += 1
    gauge_y = _gauge_point(y[: top + 1], z[: top + 1])
    y, z = y[lo:hi + 1], z[lo:hi + 1]
    keep = np.concatenate([[True], np.diff(y) > 1e-9])
    return Profile.from_points(y[keep], z[keep], kind="rail", gauge_y=gauge_y, step=_STEP)


def _gauge_point(y, z, depth: float = 0.014) -> float:
    """Innermost point `depth` below the top of a dense inner-side outline (ends at the top)."""
    level = z[-1] - depth
    below = np.nonzero(z < level)[0]
    if below.size == 0:
        raise ValueError("rail profile does not reach 14 mm below its top: no gauge point")
    i = below[-1]
    w = (level - z[i]) / (z[i + 1] - z[i])
    return float(y[i] + w * (y[i + 1] - y[i]))
