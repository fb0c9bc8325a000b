"""The PyElastica side of the rod simulation: clamps, contact and recorder classes.

PyElastica is optional: its base classes exist only once it is imported, so the
subclasses are made by a factory, :func:`elastica_classes`. The reactions read
off the rods' state (:func:`clamp_reaction`, :func:`measure_row`) are the
quantities of one table row; see :mod:`geomtrack.rods` for the physics.
"""

from __future__ import annotations

import math

import numpy as np

from .rods_contact import contact_length, node_segment_gaps
from .rods_kernels import compiled_kernels

__all__ = ["elastica_classes", "clamp_reaction", "measure_row"]


def elastica_classes(elastica):
    """PyElastica subclasses, defined only once PyElastica is importable.

    Parameters
    ----------
    elastica : module
        The imported ``elastica`` package (:func:`geomtrack.rods.require_pyelastica`).

    Returns
    -------
    PairClamps : ConstraintBase subclass
        Both clamps of one rod, ``angle(t)`` and ``rate(t)`` of the bottom one.
    PenaltyContact : NoContact subclass
        Frictionless node-to-segment penalty contact, ``k`` (N/m^2) and ``zeta``.
    Recorder : CallBackBaseClass subclass
        Appends :func:`measure_row` at the given steps to a list.
    """
    from elastica.boundary_conditions import ConstraintBase
    from elastica.callback_functions import CallBackBaseClass
    from elastica.contact_forces import NoContact

    class PairClamps(ConstraintBase):
        """Both clamps of one rod: the first node and element turned rigidly about z
        through ``angle(t)``, the last node and element fixed."""

        def __init__(self, p_bottom, p_top, q_bottom, q_top, *, angle, rate, **kwargs):
            super().__init__(**kwargs)
            self.p_bottom = np.array(p_bottom, dtype=float)
            self.p_top = np.array(p_top, dtype=float)
            self.q_bottom = np.array(q_bottom, dtype=float)
            self.q_top = np.array(q_top, dtype=float)
            self.angle = angle
            self.rate = rate

        def constrain_values(self, system, time):
            a = self.angle(time)
            compiled_kernels()["clamp_values"](system.position_collection,
                                               system.director_collection, self.p_bottom,
                                               self.p_top, self.q_bottom, self.q_top,
                                               math.cos(a), math.sin(a))

        def constrain_rates(self, system, time):
            compiled_kernels()["clamp_rates"](system.position_collection,
                                              system.director_collection,
                                              system.velocity_collection,
                                              system.omega_collection, self.rate(time))

    class PenaltyContact(NoContact):
        """Frictionless node-to-segment penalty contact between two rods."""

        def __init__(self, k, zeta):
            super().__init__()
            self.k = float(k)
            self.zeta = float(zeta)
            self.kernel = compiled_kernels()["penalty"]
            self.buffers = None

        def apply_contact(self, system_one, system_two, time=0.0):
            if self.buffers is None:
                self.buffers = []
                for rod in (system_one, system_two):
                    n = rod.position_collection.shape[1]
                    vor = np.zeros(n)
                    vor[:-1] += 0.5 * rod.rest_lengths
                    vor[1:] += 0.5 * rod.rest_lengths
                    self.buffers.append((vor, np.empty(n), np.empty(n, dtype=np.int64),
                                         np.empty(n), np.empty((3, n))))
            for (one, two), buf in zip(((system_one, system_two),
                                        (system_two, system_one)), self.buffers):
                vor, gap, seg, par, nrm = buf
                self.kernel(one.position_collection, one.radius, one.velocity_collection,
                            one.mass, vor, one.external_forces,
                            two.position_collection, two.radius, two.velocity_collection,
                            two.mass, two.external_forces, self.k, self.zeta,
                            gap, seg, par, nrm)

    class Recorder(CallBackBaseClass):
        """Clamp reactions, contact length and gaps at the steps that close a degree."""

        def __init__(self, *, steps, rows, damping):
            super().__init__()
            self.steps = steps
            self.rows = rows
            self.damping = damping
            self.k = 0

        def make_callback(self, system, time, current_step):
            if self.k >= len(self.steps) or current_step < self.steps[self.k]:
                return
            while self.k < len(self.steps) and current_step >= self.steps[self.k]:
                self.k += 1
            self.rows.append(measure_row(system, time, self.damping))

    return PairClamps, PenaltyContact, Recorder


def clamp_reaction(rod, node, elem):
    """Force and couple (lab frame) that a clamp applies to a rod end.

    Returns
    -------
    r : (3,) ndarray, m
        Position of the clamped node.
    f : (3,) ndarray, N
        Minus the internal plus external force on the node.
    c : (3,) ndarray, N m
        Minus the internal plus external couple on the element, in the lab frame.
    """
    f = -(rod.internal_forces[:, node] + rod.external_forces[:, node])
    q = rod.director_collection[:, :, elem]
    c = -(q.T @ (rod.internal_torques[:, elem] + rod.external_torques[:, elem]))
    r = rod.position_collection[:, node]
    return r, f, c


def measure_row(rods, time, damping):
    """One row of the table (SI), from the state of both rods after a step.

    Returns
    -------
    row : tuple of float
        time (s), torque at the top and the bottom clamp (N m), axial force at the
        top (N), contact length (m), smallest gap (m), kinetic energy (J), drag
        torque of the damping (N m).
    """
    m_bottom = m_top = f_top = ke = drag = 0.0
    for rod in rods:
        r, f, c = clamp_reaction(rod, 0, 0)
        m_bottom += r[0] * f[1] - r[1] * f[0] + c[2]
        r, f, c = clamp_reaction(rod, -1, -1)
        # the top clamp holds the pair against the twist: its couple is -M
        m_top -= r[0] * f[1] - r[1] * f[0] + c[2]
        f_top += f[2]
        v = rod.velocity_collection
        ke += 0.5 * float(np.sum(rod.mass * np.sum(v * v, axis=0)))
        w = rod.omega_collection
        jw = np.einsum("ijk,jk->ik", rod.mass_second_moment_of_inertia, w)
        ke += 0.5 * float(np.sum(w * jw))
        # the clamped node and element are reset by the clamp after damping: no drag
        x = rod.position_collection[:, 1:-1]
        vi = v[:, 1:-1]
        drag += damping * float(np.sum(rod.mass[1:-1] * (x[0] * vi[1] - x[1] * vi[0])))
        # angular momentum of the elements, lab frame: Q^T (J omega), z part
        lab = np.einsum("jik,jk->ik", rod.director_collection[:, :, 1:-1], jw[:, 1:-1])
        drag += damping * float(np.sum(lab[2]))
    a, b = rods
    # full search (the force pass only looks near in z): also the gap far from contact
    ga = node_segment_gaps(a.position_collection, a.radius, b.position_collection,
                           b.radius)[0]
    gb = node_segment_gaps(b.position_collection, b.radius, a.position_collection,
                           a.radius)[0]
    lb = 0.5 * (contact_length(a.position_collection[2], ga)
                + contact_length(b.position_collection[2], gb))
    gmin = min(float(ga.min()), float(gb.min()))
    return time, m_top, m_bottom, f_top, lb, gmin, ke, drag
