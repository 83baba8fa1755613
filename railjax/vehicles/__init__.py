"""Vehicle assembly and reference models.

Every model is a vector field `f(t, y, params)` ([`vehicle_field`][]) with all parameters
in one PyTree ([`Params`][]); [`load`][] reads a reference parameter set shipped in
`railjax/vehicles/data/*.toml` and returns a [`VehicleModel`][].

Models: `rjx-w1` (single suspended wheelset, 4 states), `rjx-w1-4500` (mu N = 4500 N),
`bogie` (Cooperrider-type bogie, 12 states), `bogie-s1002` (the same on S1002/UIC60 contact
tables), `coach` (Manchester benchmark vehicle 1 passenger coach).
"""

from ._bogie import (
    BogiePrimary as BogiePrimary,
    BogieSecondary as BogieSecondary,
    CooperriderBogie as CooperriderBogie,
)
from ._creep import (
    AbstractSaturation as AbstractSaturation,
    closed_form_creep as closed_form_creep,
    NoSaturation as NoSaturation,
    VermeulenJohnsonSaturation as VermeulenJohnsonSaturation,
)
from ._layout import StateLayout as StateLayout
from ._model import (
    available as available,
    from_dict as from_dict,
    from_toml as from_toml,
    load as load,
    save as save,
    to_toml as to_toml,
    VehicleModel as VehicleModel,
)
from ._params import (
    Operating as Operating,
    Params as Params,
    validate as validate,
    vehicle_field as vehicle_field,
)
from ._track import (
    AbstractTrack as AbstractTrack,
    erri_b176_psd as erri_b176_psd,
    IdealTrack as IdealTrack,
    irregular_track as irregular_track,
    IrregularTrack as IrregularTrack,
)
from ._wheelrail import (
    AbstractWheelRail as AbstractWheelRail,
    ClosedFormWheelRail as ClosedFormWheelRail,
)
from ._wheelset import SuspendedWheelset as SuspendedWheelset
from ._simulate import (
    ramp_down as ramp_down,
    RampDown as RampDown,
    simulate as simulate,
    Simulation as Simulation,
)
