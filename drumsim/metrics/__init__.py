"""What a run says about the drum: pure functions of a :class:`~drumsim.result.Result`.

Every metric reads the recorded frames, impact records and the scene in ``result.meta`` only, so
it gives the same answer on a live run, a saved-and-loaded one, either backend, or another code's
data packed into a Result. No metric imports a backend. The table :data:`METRICS` lists them all.

One concept a module:

=============  ===================================================================================
``bed``        frames of reference, the steady window, the bed's contact network, its centre of mass;
               :class:`Analysis`, a result read once (scene, frames, bed) for several metrics
``surface``    the free surface: angle of repose, toe and shoulder; velocity field, active layer
``regime``     the flow regime from measured signatures, the Froude number and its literature ranges
``energy``     kinetic energy, dissipated power, torque on the chamber, power draw
``impacts``    impact rates and speed and energy distributions per contact class
``mixing``     Lacey mixing index, segregation of two species
``parts``      finishing intensity on rigid parts along their perimeters; part contacts per class
=============  ===================================================================================

Every metric takes a Result or an :class:`Analysis` of one. Several metrics of one result share
the expensive bed analysis when given the same Analysis::

    an = metrics.Analysis(result)
    regime, repose = metrics.flow_regime(an), metrics.angle_of_repose(an)   # the bed found once

*Steady window*: time averages skip the start-up transient (the spin-up ramp, the first quarter of
the run, and the chamber's first 40 deg of turn, see :func:`steady_window`) unless a ``start``
time [s] is given. Frames and polar angles: see :mod:`drumsim.metrics.bed`.
"""
from __future__ import annotations

from .bed import (FLIGHT_GAP, LINK_GAP, STARTUP_TURN, Analysis, BedCentreOfMass, BedStructure, analysis,
                  bed_centre_of_mass, bed_structure, body_frame, drum_frame, polar_angle, rigid_velocity,
                  steady_window)
from .energy import DissipatedPower, KineticEnergy, PowerDraw, dissipated_power, kinetic_energy, power_draw, \
    torque_from_momentum
from .impacts import ImpactClass, ImpactSpectrum, impact_energies, impact_spectrum, reference_impact_speed
from .parts import PartImpactClass, PartIntensity, part_impact_classes, part_intensity
from .mixing import Mixing, Segregation, default_cell, layer_labels, mixing_index, segregation, species_labels
from .regime import (CASCADING_SAGITTA, CATARACTING_FLIGHT, CENTRIFUGING_COVERAGE, CENTRIFUGING_RIGID,
                     FLOW_REGIMES, FROUDE_RANGES, QUIET_ENERGY, RIGID_TOLERANCE, SLIPPING_SLIP, SLUMPING_QUIET,
                     SURGING_BACKWARD, FlowRegime, Signatures, flow_regime, froude_expectation, froude_number,
                     signatures)
from .surface import (SURFACE_FIT, SURFACE_SPAN, ActiveLayer, AngleOfRepose, LayerProfile, VelocityField,
                      active_layer, angle_of_repose, layer_profile, velocity_field)

#: name -> metric. Each takes a Result (or an Analysis of one) and keyword options and returns a
#: small dataclass or array.
METRICS = {
    "kinetic_energy": kinetic_energy,  # translational, rotational, flow [J] over time
    "dissipated_power": dissipated_power,  # [W], [W/m]
    "bed_centre_of_mass": bed_centre_of_mass,  # radius [m], lift angle [rad]
    "angle_of_repose": angle_of_repose,  # dynamic angle, toe, shoulder [rad]
    "flow_regime": flow_regime,  # slipping ... centrifuging, signatures, Froude expectation
    "impact_spectrum": impact_spectrum,  # frequency, v_n and 1/2 m* v_n^2 per contact class
    "power_draw": power_draw,  # torque [N m], P = -tau omega [W], per metre [W/m]
    "torque_from_momentum": torque_from_momentum,  # [N m], independent check of chamber_torque
    "mixing_index": mixing_index,  # Lacey index over time
    "segregation": segregation,  # radial segregation of two species
    "velocity_field": velocity_field,  # binned mean velocity, drum frame
    "active_layer": active_layer,  # flowing-layer thickness [m]
    "part_intensity": part_intensity,  # per part and perimeter cell: impacts, energy, load, sliding power
    "part_impact_classes": part_impact_classes,  # media-part, part-part, part-wall: rates, energy percentiles
}

__all__ = sorted(name for name, value in dict(globals()).items()
                 if not name.startswith("_") and name != "annotations" and not isinstance(value, type(__import__("sys"))))
