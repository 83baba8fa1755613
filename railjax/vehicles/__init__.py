"""Vehicle assembly and reference models.

Every model is a vector field `f(t, y, params)` ([`vehicle_field`][]) with all parameters
in one PyTree ([`Params`][]); [`load`][] reads a reference parameter set shipped in
`railjax/vehicles/data/*.toml` and returns a [`VehicleModel`][].

Models (`available()`): `rjx-w1` (single suspended wheelset, 4 states), `rjx-w1-4500`
(mu N = 4500 N), `bogie` (Cooperrider-type bogie, 12 states), `bogie-s1002` (the same on
S1002/UIC60 contact tables), `coach` (passenger coach with Manchester benchmark vehicle 1
data, S1002/UIC60, 66 states), `coach-conical` (the coach on conical wheels).

Time simulation: [`simulate`][] (also `railjax.simulate`) on ideal or irregular track
([`irregular_track`][], ERRI B176 spectra), and [`ramp_down`][] for the brute-force
nonlinear critical speed. All integration goes through `railjax.periodic.Flow`.
"""

from ._bogie import (
    BogiePrimary as BogiePrimary,
    BogieSecondary as BogieSecondary,
    CooperriderBogie as CooperriderBogie,
)
from ._coach import (
    Coach as Coach,
    CoachGeometry as CoachGeometry,
    CoachPrimary as CoachPrimary,
    CoachSecondary as CoachSecondary,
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
from ._tabulated import TabulatedWheelRail as TabulatedWheelRail
from ._wheelrail import (
    AbstractWheelRail as AbstractWheelRail,
    ClosedFormWheelRail as ClosedFormWheelRail,
    ConicalState as ConicalState,
)
from ._wheelset import SuspendedWheelset as SuspendedWheelset
from ._simulate import (
    ramp_down as ramp_down,
    RampDown as RampDown,
    simulate as simulate,
    Simulation as Simulation,
)
