"""Centre lines of the twisted pair and the shape of a whole sequence (mm, degrees).

The notation and frame of reference are those of :mod:`geomtrack.synth`.

L_B and R come from ``model.solve`` (consistent radius) or from the closed form
eq. (LB) with the frozen radius R0/sqrt(lambda0), or are given explicitly.

A scene in load mode (``[clamps] load_N``) is drawn from ``model.solve(..., load=)``:
each frame has its own clamp distance L(theta), the sliding clamp's face. A ring of
n = 3 to 6 filaments (``[filament] count``) is n copies of filament 1 turned by
2 pi k/n about the axis, with helices of radius r = R/sin(pi/n) after contact
(``Solution.helix_radius``). Both come from the model only: the closed form is a
pair's at fixed distance, explicit L_B and R a pair's (in load mode at the model's
clamp distance for that twist).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import geomtrack.model as model

from ..errors import GeomtrackError
from ..units import M_PER_MM

__all__ = ["RenderError", "FrameGeometry", "frame_geometry", "sequence_geometry",
           "centerlines"]


class RenderError(GeomtrackError, ValueError):
    """A synthetic experiment that cannot be drawn as asked (bad scene or arguments)."""


@dataclass(frozen=True)
class _Dims:
    """The set-up in mm: relaxed radius R0, relaxed length L0, clamp distance L, separation W;
    the number of filaments n and the load on the sliding clamp (N, None: fixed distance;
    L is then the untwisted clamp distance under it)."""
    R0: float
    L0: float
    L: float
    W: float
    n: int = 2
    load: float | None = None


def _dims(pair_or_scene):
    """Dimensions in mm of a :class:`~geomtrack.scene.Scene` or an SI ``model.FilamentPair``
    (or ``model.FilamentBundle``)."""
    if hasattr(pair_or_scene, "filament") and hasattr(pair_or_scene, "clamps"):
        s = pair_or_scene
        return _Dims(s.filament.radius_mm, s.filament.relaxed_length_mm,
                     s.clamps.distance_mm, s.clamps.separation_mm,
                     getattr(s.filament, "count", 2), getattr(s.clamps, "load_N", None))
    try:
        p = pair_or_scene
        return _Dims(p.R0 / M_PER_MM, p.L0 / M_PER_MM, p.L / M_PER_MM, p.W / M_PER_MM,
                     getattr(p, "n", 2))
    except AttributeError:
        raise RenderError(f"expected a Scene or a model.FilamentPair, not "
                          f"{type(pair_or_scene).__name__}") from None


@dataclass(frozen=True)
class FrameGeometry:
    """The shape of the pair at one twist angle (mm, degrees).

    Attributes
    ----------
    theta_deg : float
        Twist angle.
    contact : bool
        True when the double helix is present (theta >= theta_c).
    L_B_mm : float
        Axial length of the helix, 0 before contact.
    R_mm : float
        Filament radius R0/sqrt(lambda); after contact also the helix radius.
    theta_c_deg : float
        Contact angle computed with this frame's R, eq. (thetac); the helix starts
        at polar angle theta_c/2.
    lam : float
        Longitudinal stretch lambda.
    L_mm, W_mm : float
        Clamp distance (in load mode this frame's, the sliding clamp's face) and
        separation (for a ring, the diameter of the filaments' circle).
    n : int
        Number of filaments (2: a pair).
    helix_radius_mm : float or None
        A ring's helix radius r = R/sin(pi/n) (0 before contact); None for a pair,
        whose helix radius is R.
    contraction_mm : float or None
        Load mode: the untwisted clamp distance under the load minus L_mm; None at
        fixed distance.
    """
    theta_deg: float
    contact: bool
    L_B_mm: float
    R_mm: float
    theta_c_deg: float
    lam: float
    L_mm: float
    W_mm: float
    n: int = 2
    helix_radius_mm: float | None = None
    contraction_mm: float | None = None

    @property
    def r_mm(self):
        """Radius of the helices about the axis: R for a pair, r for a ring."""
        return self.R_mm if self.helix_radius_mm is None else self.helix_radius_mm

    @property
    def z_top_mm(self):
        """Axial position of the helix's top end, L_T/2 (NaN before contact)."""
        return (self.L_mm - self.L_B_mm) / 2 if self.contact else math.nan

    @property
    def z_bottom_mm(self):
        """Axial position of the helix's bottom end, L_T/2 + L_B (NaN before contact)."""
        return (self.L_mm + self.L_B_mm) / 2 if self.contact else math.nan

    @property
    def phase_deg(self):
        """Polar angle of filament 1 at the helix's top end, theta_c/2 (NaN before contact).

        Negative for a negative twist, whose shape is the mirror image (y -> -y).
        """
        return math.copysign(self.theta_c_deg / 2, self.theta_deg) if self.contact else math.nan

    def truth(self, frame=0):
        """Per-frame truth as a dict of scalars named as in :data:`FRAME_TRUTH_KEYS`.

        All but the in-view flags, which depend on the camera (see :func:`render_frame`).
        """
        out = {"frame": int(frame), "theta_deg": float(self.theta_deg),
               "contact": int(self.contact), "L_B_mm": float(self.L_B_mm),
               "R_mm": float(self.R_mm), "z_top_mm": float(self.z_top_mm),
               "z_bottom_mm": float(self.z_bottom_mm), "phase_deg": float(self.phase_deg),
               "lambda": float(self.lam)}
        # (a pair at fixed distance has exactly the keys it always had)
        if self.contraction_mm is not None:
            out["L_mm"] = float(self.L_mm)
            out["contraction_mm"] = float(self.contraction_mm)
        if self.helix_radius_mm is not None:
            out["helix_radius_mm"] = float(self.helix_radius_mm)
        return out


def _closed_form(d, theta):
    """Closed-form shape with the frozen radius R = R0/sqrt(lambda0).

    Eqs. (lambda1) before contact and (LB), (lambdaa) after; returns arrays
    (L_B mm, R mm, contact, theta_c rad of R, lambda, sequence theta_c rad).
    """
    lam0 = d.L / d.L0
    R = d.R0 / math.sqrt(lam0)
    tc = float(model.contact_angle(d.W, R))
    theta = np.asarray(theta, dtype=float)
    contact = np.abs(theta) >= tc  # a negative twist is the mirror image
    Dq = R * np.maximum(np.abs(theta) - tc, 0.0) / d.L
    Dw = math.sqrt(max((d.W - 2 * R) * (d.W + 2 * R), 0.0)) / d.L
    with np.errstate(invalid="ignore", divide="ignore"):
        lB = np.where(Dw + Dq > 0, Dq / (Dw + Dq), 1.0)  # eq. (LB)
    lam_after = lam0 * np.sqrt(1 + (Dw + Dq) ** 2)  # eq. (lambdaa)
    lam_before = lam0 * np.sqrt(1 + (d.W / d.L * np.sin(theta / 2)) ** 2)  # eq. (lambda1)
    lam = np.where(contact, lam_after, lam_before)
    L_B = np.where(contact, lB * d.L, 0.0)
    return L_B, np.full_like(theta, R), contact, np.full_like(theta, tc), lam, tc, {}


def _model_shape(pair_or_scene, d, theta):
    """Shape from ``model.solve`` (consistent radius); None if the model has no ``solve``."""
    try:
        solve = model.solve
    except AttributeError:
        return None
    if hasattr(pair_or_scene, "pair"):
        pair = pair_or_scene.pair()
    else:
        pair = pair_or_scene
    theta = np.asarray(theta, dtype=float)
    sol = solve(pair, theta) if d.load is None else solve(pair, theta, load=d.load)
    L_B = np.broadcast_to(np.asarray(sol.L_B, dtype=float) / M_PER_MM, theta.shape)
    contact = np.broadcast_to(np.asarray(sol.contact, dtype=bool), theta.shape)
    lam = np.broadcast_to(np.asarray(sol.stretch, dtype=float), theta.shape)
    # Before contact the filament radius is R0/sqrt(lambda) whatever sol.R says.
    R = np.where(contact, np.asarray(sol.R, dtype=float) / M_PER_MM, d.R0 / np.sqrt(lam))
    extra = {}
    if d.n == 2:
        tc_frame = model.contact_angle(d.W, R)
    else:
        # the helices' radius takes the pair's R in the contact geometry
        r = np.where(contact, np.asarray(sol.helix_radius, dtype=float) / M_PER_MM, 0.0)
        tc_frame = model.contact_angle(d.W, np.where(contact, r, R / math.sin(math.pi / d.n)))
        extra["helix_radius_mm"] = r
    if d.load is not None:
        extra["L_mm"] = np.asarray(sol.L, dtype=float) / M_PER_MM
        extra["contraction_mm"] = np.asarray(sol.contraction, dtype=float) / M_PER_MM
    tc_seq = float(np.ravel(np.asarray(sol.theta_c, dtype=float))[0])
    return np.where(contact, L_B, 0.0), R, contact, tc_frame, lam, tc_seq, extra


def sequence_geometry(pair_or_scene, theta_deg, *, geometry="model"):
    """Shape of the pair at each twist angle, from the model or the closed form.

    Parameters
    ----------
    pair_or_scene : Scene or model.FilamentPair
    theta_deg : (N,) array_like of float, degrees
    geometry : {"model", "closed_form"}
        ``"model"``: L_B and R from ``model.solve`` (consistent radius; falls back to
        the closed form while the model package has no ``solve``). ``"closed_form"``:
        eq. (LB) with the frozen radius R0/sqrt(lambda0).

    Returns
    -------
    frames : list of FrameGeometry, one per angle
    theta_c_deg : float
        The sequence's contact angle.
    used : str
        ``"model"``, ``"closed_form"``, or ``"closed_form (model.solve unavailable)"``.
    """
    d = _dims(pair_or_scene)
    theta_deg = np.atleast_1d(np.asarray(theta_deg, dtype=float))
    if not np.all(np.isfinite(theta_deg)):
        raise RenderError(f"theta_deg = {theta_deg!r}: expected finite angles")
    theta = np.radians(theta_deg)
    if geometry == "closed_form" and (d.n != 2 or d.load is not None):
        raise RenderError("render.geometry = 'closed_form' is eq. (LB), a pair's at fixed "
                          "distance: expected 'model' for "
                          + ("a load mode" if d.load is not None else f"{d.n} filaments"))
    if geometry == "model":
        out = _model_shape(pair_or_scene, d, theta)
        used = "model"
        if out is None:
            out = _closed_form(d, theta)
            used = "closed_form (model.solve unavailable)"
    elif geometry == "closed_form":
        out = _closed_form(d, theta)
        used = "closed_form"
    else:
        raise RenderError(f"geometry = {geometry!r}: expected 'model' or 'closed_form'")
    L_B, R, contact, tc, lam, tc_seq, extra = out
    if not extra:
        frames = [FrameGeometry(float(t), bool(c), float(lb), float(r), math.degrees(float(k)),
                                float(lm), d.L, d.W)
                  for t, c, lb, r, k, lm in zip(theta_deg, contact, L_B, R, tc, lam)]
        return frames, math.degrees(tc_seq), used
    n = theta_deg.size
    Ls = extra.get("L_mm", np.full(n, d.L))
    hr = extra.get("helix_radius_mm")
    cn = extra.get("contraction_mm")
    frames = [FrameGeometry(float(theta_deg[i]), bool(contact[i]), float(L_B[i]), float(R[i]),
                            math.degrees(float(tc[i])), float(lam[i]), float(Ls[i]), d.W,
                            n=d.n, helix_radius_mm=None if hr is None else float(hr[i]),
                            contraction_mm=None if cn is None else float(cn[i]))
              for i in range(n)]
    return frames, math.degrees(tc_seq), used


def frame_geometry(pair_or_scene, theta_deg, *, L_B_mm=None, R_mm=None, geometry="model"):
    """Shape of the pair at one twist angle.

    Parameters
    ----------
    pair_or_scene : Scene or model.FilamentPair
    theta_deg : float, degrees
    L_B_mm, R_mm : float, optional
        Explicit helix length and radius (mm). Given together they override
        ``geometry``; the pair is then in contact iff theta >= theta_c(R) (eq.
        (thetac) with this R), and lambda is the arc length over L0 (eqs. (LBs),
        (LTs)). ``R_mm`` alone before contact sets the straight filaments' radius.
    geometry : {"model", "closed_form"}

    Returns
    -------
    FrameGeometry
    """
    d = _dims(pair_or_scene)
    theta_deg = float(theta_deg)
    if not math.isfinite(theta_deg):
        raise RenderError(f"theta_deg = {theta_deg!r}: expected a finite angle")
    if L_B_mm is None and R_mm is None:
        return sequence_geometry(pair_or_scene, [theta_deg], geometry=geometry)[0][0]
    if d.n != 2:
        raise RenderError(f"explicit L_B_mm and R_mm draw a pair: not {d.n} filaments")
    contraction = None
    if d.load is not None:
        # load mode: the clamp distance at this twist is the model's under the load
        # (with L_B and R given, only where the sliding clamp is comes from the model)
        sol = model.solve(pair_or_scene.pair() if hasattr(pair_or_scene, "pair")
                          else pair_or_scene, np.radians([theta_deg]), load=d.load)
        contraction = float(sol.contraction[0]) / M_PER_MM
        d = _Dims(d.R0, d.L0, float(sol.L[0]) / M_PER_MM, d.W, d.n, d.load)
    if R_mm is None or not (R_mm > 0) or not math.isfinite(R_mm):
        raise RenderError(f"R_mm = {R_mm!r}: expected a positive radius in mm "
                          "(give R_mm with L_B_mm)")
    if 2 * R_mm > d.W:
        raise RenderError(f"R_mm = {R_mm!r}: the filaments (diameter {2 * R_mm:g} mm) "
                          f"would overlap at the clamps, W = {d.W:g} mm")
    theta = abs(math.radians(theta_deg))  # a negative twist is the mirror image
    tc = float(model.contact_angle(d.W, R_mm))
    if L_B_mm is None:
        L_B_mm = 0.0
    if not (0 <= L_B_mm <= d.L) or not math.isfinite(L_B_mm):
        raise RenderError(f"L_B_mm = {L_B_mm!r}: expected a helix length between 0 and "
                          f"L = {d.L:g} mm")
    contact = theta >= tc and L_B_mm is not None and (L_B_mm > 0 or theta == tc)
    if contact:
        L_Bs = math.hypot(L_B_mm, R_mm * (theta - tc))  # eq. (LBs)
        L_Ts = math.hypot(d.L - L_B_mm, math.sqrt((d.W - 2 * R_mm) * (d.W + 2 * R_mm)))  # (LTs)
        lam = (L_Bs + L_Ts) / d.L0
    else:
        lam = math.hypot(d.L, d.W * math.sin(theta / 2)) / d.L0  # eq. (lambda1)
        L_B_mm = 0.0
    return FrameGeometry(theta_deg, contact, float(L_B_mm), float(R_mm), math.degrees(tc),
                         lam, d.L, d.W, contraction_mm=contraction)


def _helix_phi(g, s):
    """Polar angle (rad) of filament 1 at helix parameter s in [0, 1]."""
    tc = math.radians(g.theta_c_deg)
    th = math.radians(g.theta_deg)
    return math.copysign(1.0, th) * (tc / 2 + max(abs(th) - tc, 0.0) * s)


def _filament1(g, *, n_helix, n_top=2, n_bottom=2):
    """Polyline (M, 3) of filament 1's centre line in mm: top straight, helix, bottom straight."""
    L, W, R = g.L_mm, g.W_mm, g.r_mm
    th = math.radians(g.theta_deg)
    top = np.array([W / 2, 0.0, 0.0])
    bottom = np.array([W / 2 * math.cos(th), W / 2 * math.sin(th), L])
    if not g.contact:
        s = np.linspace(0.0, 1.0, max(n_top + n_bottom + n_helix - 2, 2))[:, None]
        return top + s * (bottom - top)
    s = np.linspace(0.0, 1.0, max(n_helix, 2))
    phi = _helix_phi(g, s)
    z = g.z_top_mm + g.L_B_mm * s
    helix = np.column_stack([R * np.cos(phi), R * np.sin(phi), z])
    st = np.linspace(0.0, 1.0, max(n_top, 2))[:-1, None]
    sb = np.linspace(0.0, 1.0, max(n_bottom, 2))[1:, None]
    return np.vstack([top + st * (helix[0] - top), helix, helix[-1] + sb * (bottom - helix[-1])])


def _both(line1):
    """(2, M, 3): filament 2 is filament 1 turned by pi about the z axis."""
    line2 = line1 * np.array([-1.0, -1.0, 1.0])
    return np.stack([line1, line2])


def _turned(line1, n):
    """(n, M, 3): filament k + 1 is filament 1 turned by 2 pi k/n about the z axis (for
    n = 2 exactly :func:`_both`)."""
    if n == 2:
        return _both(line1)
    out = [line1]
    for k in range(1, n):
        a = 2.0 * math.pi * k / n
        c, s = math.cos(a), math.sin(a)
        x, y = line1[..., 0], line1[..., 1]
        out.append(np.stack([c * x - s * y, s * x + c * y, line1[..., 2]], axis=-1))
    return np.stack(out)


def centerlines(pair_or_scene, theta, *, L_B=None, R=None, geometry="model", n=721):
    """3-D centre lines of both filaments at one twist angle.

    Parameters
    ----------
    pair_or_scene : Scene or model.FilamentPair
    theta : float, degrees
    L_B, R : float, optional, mm
        Explicit helix length and radius (see :func:`frame_geometry`).
    geometry : {"model", "closed_form"}
    n : int
        Points per filament (>= 6), shared between the straight segments and the
        helix in proportion to their axial lengths; the helix ends are points.

    Returns
    -------
    lines : (F, n, 3) ndarray of float, mm
        ``lines[k, i] = (x, y, z)`` of filament k+1 (F = 2 for a pair, the scene's
        ``filament.count`` for a ring), from the fixed clamp (z = 0) to the turned
        clamp (z = L, this frame's in load mode).
    geometry : FrameGeometry
        What was used (L_B, R, contact, theta_c, lambda, helix ends, phase).
    """
    if not isinstance(n, (int, np.integer)) or n < 6:
        raise RenderError(f"n = {n!r}: expected a whole number of points >= 6")
    g = frame_geometry(pair_or_scene, theta, L_B_mm=L_B, R_mm=R, geometry=geometry)
    if not g.contact:
        return _turned(_filament1(g, n_helix=n - 2), g.n), g
    L = g.L_mm
    zt = g.z_top_mm
    # Points to each part in proportion to axial length: n = n_top + n_helix + n_bottom - 2.
    n_h = max(2, int(round((n - 2) * g.L_B_mm / L)) + 2) if g.L_B_mm > 0 else 2
    n_h = min(n_h, n - 2)
    rest = n - n_h + 2
    n_t = max(2, min(rest - 2, int(round(rest * zt / (2 * zt))) if zt > 0 else 2))
    n_b = rest - n_t
    if n_b < 2:
        n_t, n_b = rest - 2, 2
    line = _filament1(g, n_helix=n_h, n_top=n_t, n_bottom=n_b)
    return _turned(line, g.n), g
