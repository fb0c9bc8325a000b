"""The elasto-geometric model of a twisted pair of neo-Hookean filaments (SI units).

Chopin, Biswas & Kudrolli, "Energetics of twisted elastic filament pairs",
Phys. Rev. E 109, 025003 (2024). Pure numpy/scipy, no I/O. Installed as
``geomtrack.model``; it imports nothing of geomtrack but the error base.

>>> import numpy as np
>>> import geomtrack.model as model
>>> pair = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)
>>> sol = model.solve(pair, np.radians(np.arange(0, 1801)))
>>> sol.theta_c, sol.torque.shape                                   # doctest: +SKIP

``solve(pair, theta, load=F)`` frees the clamp distance under a prescribed axial
force F (N); ``FilamentBundle(n, ...)`` is a ring of n = 2 to 6 filaments, which
``solve`` takes like a pair.
"""

from .params import FilamentPair, ModelError, ModelWarning
from .bundle import FilamentBundle, straight_gap, straight_contact_angle, helix_gap
from .kinematics import theta_c, contact_angle, stretch_before_contact, helix_state
from .energy import (TERMS, twist_energy, stretch_energy, bend_energy, contact_energy)
from .solve import Solution, solve, energy_fractions, energy_at
from .load import untwisted_length, contact_length
from . import hookean
from .control import (TorqueRoots, Hysteresis, invert_torque, hysteresis,
                      energy_from_torque)
from .material import nominal_stress, fit_shear_modulus

__all__ = ["ModelError", "ModelWarning", "FilamentPair", "FilamentBundle", "straight_gap",
           "straight_contact_angle", "helix_gap", "untwisted_length", "contact_length",
           "theta_c", "contact_angle",
           "solve", "Solution", "energy_fractions", "energy_at", "stretch_before_contact", "helix_state",
           "hookean", "TorqueRoots", "Hysteresis", "invert_torque", "hysteresis",
           "energy_from_torque", "nominal_stress", "fit_shear_modulus", "TERMS",
           "twist_energy", "stretch_energy", "bend_energy", "contact_energy"]
