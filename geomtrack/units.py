"""Unit factors between the model's SI and the lab's mm, MPa, degrees, N mm and mJ.

The model (:mod:`geomtrack.model`) computes in SI only; scene files, the command
line, tables and figures speak the lab's units. Each conversion happens once, at
that edge, with one of these factors. A factor is multiplied by to convert in the
direction its name reads (``x_mm * M_PER_MM`` is metres) and divided by to go back
(``x_m / M_PER_MM`` is mm): each use keeps the operation it always had, so results
stay the same to the last bit (``x * 1e-3`` and ``x / 1e3`` can differ there).

Attributes
----------
M_PER_MM : float
    Metres in a millimetre (lengths: scene mm -> model m).
MM_PER_M : float
    Millimetres in a metre (lengths: model m -> lab mm).
PA_PER_MPA : float
    Pascals in a megapascal (moduli: scene MPa -> model Pa).
MPA_PER_PA : float
    Megapascals in a pascal (moduli: model Pa -> lab MPa).
NMM_PER_NM : float
    Newton millimetres in a newton metre (torques).
MJ_PER_J : float
    Millijoules in a joule (energies).
DEG_PER_RAD : float
    Degrees in a radian (angles).

Examples
--------
>>> from geomtrack.units import M_PER_MM, PA_PER_MPA
>>> 1.27 * M_PER_MM, 1.43 * PA_PER_MPA
(0.00127, 1430000.0)
"""

from __future__ import annotations

import math

__all__ = ["M_PER_MM", "MM_PER_M", "PA_PER_MPA", "MPA_PER_PA", "NMM_PER_NM", "MJ_PER_J",
           "DEG_PER_RAD"]

#: metres in a millimetre (lengths: scene mm -> model m).
M_PER_MM = 1e-3
#: mm in a metre (lengths: model m -> lab mm).
MM_PER_M = 1e3
#: pascals in a megapascal (moduli: scene MPa -> model Pa).
PA_PER_MPA = 1e6
#: megapascals in a pascal (moduli: model Pa -> lab MPa).
MPA_PER_PA = 1e-6
#: N mm in a newton metre (torques).
NMM_PER_NM = 1e3
#: mJ in a joule (energies).
MJ_PER_J = 1e3
#: degrees in a radian (angles).
DEG_PER_RAD = 180.0 / math.pi
