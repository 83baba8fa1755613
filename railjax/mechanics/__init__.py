"""Generic mechanical building blocks: small-angle rigid bodies and force elements.

Nothing here knows about railways; `railjax.vehicles` assembles these into vehicles.
"""

from ._bodies import (
    point_displacement as point_displacement,
    point_jacobian as point_jacobian,
    POSE as POSE,
    RigidBody as RigidBody,
)
from ._elements import (
    AbstractForceElement as AbstractForceElement,
    BumpStop as BumpStop,
    LinearDamper as LinearDamper,
    LinearSpring as LinearSpring,
    PiecewiseLinearDamper as PiecewiseLinearDamper,
    SeriesSpringDamper as SeriesSpringDamper,
    YawDamper as YawDamper,
)
