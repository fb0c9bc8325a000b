"""Sequence values: the contact angle theta_c and the radius at one turn, R_360.

theta_c is estimated from the whole sequence, to a fraction of the frame step,
by fitting the onset of the bundle length L_B(theta).

Why this method: just after contact the helix grows from zero length, and the
closed form of the paper (eq. (LB)) gives its shape,

    l_B = Dq / (Dw + Dq),   Dq = R (theta - theta_c) / L,   Dw = sqrt(W^2 - 4R^2) / L,

i.e. ``L_B = L x / (1 + x)`` with ``x = a (theta - theta_c)`` and
``a = R / (L Dw)``: linear at onset, with a known saturation. The measured
L_B of :func:`geomtrack.measure.measure_frame` is located geometrically (where
the straight segments meet the helix), not where a gap closes, so it is
unbiased down to L_B ~ 0 and the extrapolation to L_B = 0 is well defined.
The fit keeps ``a`` free (it absorbs the difference between the frozen and the
self-consistent radius and the bend and contact terms, which change the slope
but not the zero) and uses only the onset (L_B up to 2 % of L, at least three
contact frames): on the model's own L_B(theta) for the paper's set-up this
recovers theta_c to 0.02 degree with 1-degree steps and 0.2 degree with
30-degree steps, where a wider window would pick up the curvature of the
model's L_B that the closed form does not have. Points are weighted by
``1 / L_B_err^2``. The frames before contact bracket the result: it must lie
between the last frame out of contact and the first in contact (it is clipped
there otherwise, and the method says so).

With the measured helix radius and the scene, the onset fit is weighted with an
independent estimate, the contact condition below, by their errors: a bias of
L_B common to the onset frames (a helix end located a fraction of a pixel off on
a shaded filament) moves the onset fit's zero by bias / (dL_B/dtheta), a degree
for 0.1 mm on the paper's pair, while the contact condition turns a micrometre
of R into 0.006 degree there (and into degrees for a nearly touching pair, where
the weights leave theta_c to the onset fit).

When the steps are too coarse for the onset fit (fewer than two frames with L_B below
2 % of L: steps of tens of degrees), the contact condition alone is used:
W cos(theta_c/2) = 2R (eq. (thetac)) with the measured helix radius carried
back to the onset; on the fixtures this gives theta_c to 0.01 degree with
30-degree steps (``docs/accuracy.md``), because for W >> D0 theta_c depends
weakly on R. It needs ``R_mm`` and the scene.
"""

from __future__ import annotations

import math

import numpy as np

import geomtrack.model as model

from .segment import MeasureError

__all__ = ["estimate_theta_c", "theta_c_frames", "radius_at", "ONSET_FRACTION"]

#: L_B / L up to which frames count as "onset" for the theta_c fit.
ONSET_FRACTION = 0.02


def _as_1d(name, a, n=None, dtype=float):
    a = np.asarray(a, dtype=dtype).ravel()
    if n is not None and a.size != n:
        raise MeasureError(f"{name} has {a.size} values: expected {n}, one per frame")
    return a


def estimate_theta_c(theta_deg, contact, L_B_mm, *, L_B_err_mm=None, scene=None, R_mm=None,
                     R_err_mm=None):
    """Contact angle of a sequence from the onset of L_B(theta).

    Parameters
    ----------
    theta_deg : (N,) array_like of float, degrees
    contact : (N,) array_like of bool
    L_B_mm : (N,) array_like of float, mm
        NaN where a frame was not measured (such frames are ignored).
    L_B_err_mm : (N,) array_like of float, mm, optional
        One-sigma errors, used as weights (default: equal weights).
    scene : Scene, optional
        Gives L for the closed-form shape and the contact angle of a pair in
        contact from the first frame (W ~ D0). Without it the onset is fitted by a
        quadratic in theta.
    R_mm : (N,) array_like of float, mm, optional
        Measured helix radius per frame (NaN before contact). With the scene, it
        gives the contact condition's estimate: alone when the steps are too
        coarse for the onset fit, and weighted with the onset fit otherwise
        (with ``L_B_err_mm``, which the weights need; see Notes).
    R_err_mm : (N,) array_like of float, mm, optional
        The frames' errors of R: their systematic part (the edge model's) is
        common to every frame and does not average out, so the geometric
        estimate's error is at least their median.

    Returns
    -------
    theta_c_deg : float
    theta_c_err_deg : float
        One standard deviation: the onset fit's (residual-scaled), the contact
        condition's (from R's), or their weighted mean's.
    method : str
        How it was obtained.

    Notes
    -----
    See the module docstring for why the closed-form onset (eq. (LB)) is fitted.
    When fewer than two frames fall in the onset window (L_B <= 2 % of L: steps
    of tens of degrees or more), the extrapolation from far along the curve is
    no longer reliable (the model's L_B(theta) leaves the closed form), and the
    contact condition itself is used instead: W cos(theta_c/2) = 2R (eq.
    (thetac)), with R the measured helix radius carried to the onset by a line
    through the contact frames near it. For W >> D0 this is well conditioned
    (d theta_c / dR = 4 / (W sin(theta_c/2)), about 0.006 degree per micrometre
    for the paper's set-up) and does not depend on the frame step at all. At
    finer steps the two estimates are independent, and their weighted mean is
    returned (the module docstring says why).
    Without a contact frame, theta_c is NaN ("no contact"); with one contact
    frame only, theta_c is the middle of the bracket between the last frame out
    of contact and the first in contact, with the bracket's uniform-distribution
    error. A sequence in contact from its first frame has no measured theta_c
    (NaN, and the method says why): the frames do not show where contact began.
    """
    th = _as_1d("theta_deg", theta_deg)
    n = th.size
    c = _as_1d("contact", contact, n, dtype=float)
    lb = _as_1d("L_B_mm", L_B_mm, n)
    err = np.ones(n) if L_B_err_mm is None else _as_1d("L_B_err_mm", L_B_err_mm, n)
    good = np.isfinite(th) & np.isfinite(c) & np.isfinite(lb)
    order = np.argsort(th[good], kind="stable")
    th, c, lb, err = th[good][order], c[good][order] > 0.5, lb[good][order], err[good][order]
    err = np.where(np.isfinite(err) & (err > 0), err, np.nanmedian(np.where(err > 0, err, np.nan))
                   if np.any(err > 0) else 1.0)
    if th.size == 0:
        return math.nan, math.nan, "no measured frame"
    if not c.any():
        return math.nan, math.nan, "no contact in the sequence"
    first = int(np.argmax(c))
    if first == 0:
        # Nothing in the frames says where contact began: a value computed from the
        # scene here would be the model's, and would agree with it by construction.
        return math.nan, math.nan, (f"in contact from the first frame (theta = {th[0]:g} "
                                    "deg): theta_c lies before it and is not measured")
    # Contact persists as the twist grows: the flags' step from out of contact to
    # in contact is where the fewest flags disagree with it. Where several steps
    # tie (a lone contact flag followed by one out of contact), the bracket spans
    # them all and the onset is fitted on the contact frames after the last one.
    # a step before frame j: the contact flags before j and the others from j on
    wrong = np.cumsum(np.concatenate([[False], c[:-1]])) + np.cumsum((~c)[::-1])[::-1]
    steps = np.flatnonzero(wrong == wrong.min())        # first frame in contact
    steps = steps[steps > 0]
    if steps.size:
        first, last = int(steps.min()), int(steps.max())
    else:
        last = first
    lo_b, hi_b = th[first - 1], th[last]
    idx = np.flatnonzero(c & (th >= hi_b) & (lb > 0))
    L = scene.clamps.distance_mm if scene is not None else None
    scale = L if L is not None else float(np.max(lb[idx])) if idx.size else 1.0
    # the contact condition's estimate (eq. thetac) from the measured R: alone at
    # coarse steps, weighted with the onset fit at fine ones
    geo = None
    if scene is not None and R_mm is not None:
        R_err = (None if R_err_mm is None
                 else _as_1d("R_err_mm", R_err_mm, n)[good][order])
        geo = _geometric(th, c, _as_1d("R_mm", R_mm, n)[good][order], scene,
                         0.5 * (lo_b + hi_b), R_err=R_err)
    # Frames at one angle are replicates: what constrains the onset is the number
    # of distinct angles, not of frames (seven copies of one angle fit no slope).
    if _distinct(th[idx[lb[idx] <= ONSET_FRACTION * scale]]) < 2:
        if geo is not None:
            tc, tc_err, method = geo
            method += " (steps too coarse for the onset fit)"
            if not lo_b <= tc <= hi_b:
                tc, tc_err = _clipped(tc, tc_err, lo_b, hi_b)
                method += " (clipped to the bracket of the contact flags)"
            return float(tc), float(tc_err), method
    if _distinct(th[idx]) < 2:
        step = hi_b - lo_b
        return 0.5 * (lo_b + hi_b), step / math.sqrt(12), \
            "bracket between the last frame out of contact and the first in contact"
    scale = L if L is not None else float(np.max(lb[idx]))
    sel = idx[lb[idx] <= ONSET_FRACTION * scale]
    if _distinct(th[sel]) < 3:
        sel = idx[np.isin(th[idx], np.unique(th[idx])[:3])]
    t, y, s = th[sel], lb[sel], err[sel]
    a_fixed = None
    if _distinct(t) < 3 and scene is not None:
        # Too few frames to fit the slope too: take it from eq. (LB),
        # a = R / (L Dw) = R / sqrt(W^2 - 4R^2) per radian, R = R0/sqrt(lambda0).
        R = scene.filament.radius_mm / math.sqrt(L / scene.filament.relaxed_length_mm)
        W = scene.clamps.separation_mm
        a_fixed = R / math.sqrt(max((W - 2 * R) * (W + 2 * R), 1e-300)) * math.pi / 180
    tc, tc_err, how = _fit_onset(t, y, s, L, a_fixed=a_fixed)
    method = f"{how} on {sel.size} frames with L_B <= {max(y):.3g} mm"
    if geo is not None and L_B_err_mm is not None:
        # (the weights need the onset fit's error, which unit weights do not give)
        tc, tc_err, method = _combined((tc, tc_err, method), geo)
    if not lo_b <= tc <= hi_b:
        tc, tc_err = _clipped(tc, tc_err, lo_b, hi_b)
        method += " (clipped to the bracket of the contact flags)"
    return float(tc), float(tc_err), method


def theta_c_frames(status, *, view_doubt=None):
    """The frames theta_c is estimated from, and what the method should say of them.

    Parameters
    ----------
    status : (N,) array_like of str
        The frames' status.
    view_doubt : str, optional
        The status the first frame's check gives every frame when it doubts the
        view as a whole (``calibration["suspect"]``).

    Returns
    -------
    use : (N,) ndarray of bool
        The frames measured ``ok``; where there is none and the view is doubted,
        the frames doubted by that check alone (no doubt of their own): the
        check says the edges may not be the silhouette, which says nothing of
        where contact begins.
    note : str
        "" or, for those frames, ", from frames marked '<doubt>'" (to append
        to the method).
    """
    status = np.asarray(status).astype(str)
    ok = status == "ok"
    if ok.any() or not view_doubt:
        return ok, ""
    alone = status == view_doubt
    return alone, (f", from frames marked '{view_doubt}'" if alone.any() else "")


def _distinct(theta):
    """Number of distinct angles in ``theta`` (replicate frames count once)."""
    return int(np.unique(theta).size)


#: A measured R further than this (degrees) from the onset is carried to it with
#: an error as large as the carrying: the filaments thin with the twist by up to
#: a few per cent a turn (eqs. (R), (lambdaa)), and a line through frames a turn
#: or more away does not know the curve's shape.
FAR_FROM_ONSET_DEG = 180.0


# Fewer distinct angles than this near the onset cannot show how R(theta) bends
# there (a parabola through three or four points follows their noise).
_FEW_ANGLES = 5


def _clipped(tc, tc_err, lo, hi):
    """theta_c moved into the contact flags' bracket [lo, hi], and its error.

    An estimate outside the bracket disagrees with the flags: one of them is
    wrong (a frame in contact measured without it moves the bracket), and which
    one is not known. The error then covers both: at least the distance the
    estimate was moved, and at least the bracket's own spread (width / sqrt 12).
    """
    moved = min(max(tc, lo), hi)
    return moved, max(tc_err, abs(tc - moved), (hi - lo) / math.sqrt(12))


def _geometric(th, c, R, scene, guess, *, R_err=None):
    """theta_c from W cos(theta_c/2) = 2R (eq. (thetac)) with the measured R at onset."""
    ok = c & np.isfinite(R)
    if ok.sum() < 1:
        return None
    k = int(np.argmin(np.abs(th[ok] - guess)))
    R_near = float(R[ok][k])
    Rc, sR = _radius_line(th[ok], R[ok], guess)
    far = not np.isfinite(Rc)
    if far:
        # no measured R near the onset: the nearest one, with an error that covers
        # the slow thinning of the filaments over a run (a few per cent)
        Rc = R_near
    W = scene.clamps.separation_mm
    d = (W - 2 * Rc) * (W + 2 * Rc)
    if d <= 0:
        return None
    tc = math.degrees(model.contact_angle(W, Rc))
    # The line's error at the onset (its scatter and a parabola's departure from
    # it) is honest where many frames follow contact; with a few frames far apart
    # (steps of tens of degrees) neither shows how R bends just after contact,
    # and the spread of R over the window, its trend included, bounds that.
    steps = np.diff(np.unique(th))
    near = ok & (np.abs(th - guess) <= max(60.0, 3 * float(np.median(steps))
                                           if steps.size else 60.0))
    if _distinct(th[near]) < _FEW_ANGLES or not np.isfinite(sR):
        spread = (float(np.std(R[near], ddof=1) / math.sqrt(near.sum())) if near.sum() > 2
                  else 0.002 * Rc)
        sR = max(sR, spread) if np.isfinite(sR) else spread
    if far:
        sR = 0.03 * Rc
    elif abs(th[ok][k] - guess) > FAR_FROM_ONSET_DEG:
        sR = math.hypot(sR, Rc - R_near)
    if R_err is not None:
        e = R_err[ok]
        e = e[np.isfinite(e) & (e > 0)]
        if e.size:
            sR = math.hypot(sR, float(np.median(e)))
    dtc = math.degrees(4 / math.sqrt(d)) * sR
    return tc, dtc, (f"contact condition W cos(theta_c/2) = 2R (eq. thetac) with the measured "
                     f"R = {Rc:.4f} mm at onset")


def _combined(onset, geo):
    """The onset fit and the contact condition, weighted by their errors.

    The two are independent: one is the extrapolation of L_B(theta) to zero, the
    other the measured R put into eq. (thetac). A bias of L_B common to the onset
    frames (a helix end located a fraction of a pixel inward on a shaded filament)
    moves the first by bias / (dL_B/dtheta), about 11 degrees per mm on the paper's
    pair, while a bias of R moves the second by 4/sqrt(W^2 - 4R^2) rad per mm,
    0.006 degree per micrometre there: which is better depends on the set-up
    (W near 2R makes eq. (thetac) ill-conditioned) and on the frames, and the
    errors say which. Where the two disagree beyond their errors, the error is
    scaled up by sqrt(chi^2) (one degree of freedom), as for any weighted mean of
    inconsistent measurements, and is at least half their difference (the
    scaled error shrinks with the smaller of the two errors, while one estimate
    is off by the difference).
    """
    (t1, s1, m1), (t2, s2, m2) = onset, geo
    if not (math.isfinite(s1) and s1 > 0):
        return t2, s2, m2
    if not (math.isfinite(s2) and s2 > 0):
        return t1, s1, m1
    w1, w2 = 1.0 / s1 ** 2, 1.0 / s2 ** 2
    tc = (w1 * t1 + w2 * t2) / (w1 + w2)
    err = 1.0 / math.sqrt(w1 + w2)
    chi2 = (t1 - t2) ** 2 / (s1 ** 2 + s2 ** 2)
    err *= math.sqrt(max(chi2, 1.0))
    if chi2 > 1.0:
        # with one error far below the other the scaled error still shrinks with
        # it, while one of the two is off by their difference: cover both
        err = max(err, 0.5 * abs(t1 - t2))
    return tc, err, (f"weighted mean of the {m1} ({t1:.3f} +- {s1:.3g} deg) and the "
                     f"{m2} ({t2:.3f} +- {s2:.3g} deg)")


def _fit_onset(t, y, s, L, *, a_fixed=None):
    """Weighted fit of the onset; returns (theta_c, error, description)."""
    from scipy.optimize import least_squares

    if a_fixed is not None:
        def res1(p):
            x = a_fixed * (t - p[0])
            return (L * x / (1 + x) - y) / s
        # invert the closed form at the first point for a start
        x0 = y[0] / max(L - y[0], 1e-9)
        r = least_squares(res1, [t[0] - x0 / a_fixed], x_scale="jac")
        jj = float(np.sum(r.jac ** 2))
        chi2 = float(r.fun @ r.fun) / max(t.size - 1, 1)
        err = math.sqrt(max(chi2, 1.0) / jj) if jj > 0 else math.nan
        return (float(r.x[0]), err,
                "closed-form onset fit (eq. LB) with the slope of the scene's geometry")

    # first guess: a line through the points
    if t.size >= 2 and np.ptp(t) > 0:
        k, b = np.polyfit(t, y, 1, w=1 / s)
        t0 = -b / k if k > 0 else t[0]
    else:
        k, t0 = 1.0, t[0]
    t0 = min(t0, t[0])
    if L is not None:
        def res(p):
            x = p[1] * (t - p[0])
            return (L * x / (1 + x) - y) / s       # eq. (LB), closed-form shape
        p0 = [t0, max(k, 1e-9) / L]
        how = "closed-form onset fit L_B = L x/(1+x), x = a (theta - theta_c) (eq. LB)"
    else:
        def res(p):
            d = t - p[0]
            return (p[1] * d + (p[2] * d * d if t.size > 2 else 0.0) - y) / s
        p0 = [t0, max(k, 1e-9), 0.0]
        how = "quadratic onset fit of L_B(theta)"
    r = least_squares(res, p0, x_scale="jac")
    J = r.jac
    dof = max(t.size - len(p0), 1)
    chi2 = float(r.fun @ r.fun) / dof
    try:
        cov = np.linalg.inv(J.T @ J) * max(chi2, 1.0)
        err = float(math.sqrt(max(cov[0, 0], 0.0)))
    except np.linalg.LinAlgError:
        err = math.nan
    if t.size <= len(p0):
        err = math.nan if not np.isfinite(err) else err
    return float(r.x[0]), err, how


def radius_at(theta_deg, R_mm, at_deg=360.0):
    """Helix radius at a given twist angle (default one full turn, R_360).

    Parameters
    ----------
    theta_deg : (N,) array_like of float, degrees
    R_mm : (N,) array_like of float, mm
        NaN where not measured (before contact, failed frames).
    at_deg : float, degrees

    Returns
    -------
    R : float, mm
        A straight-line fit of R(theta) over the frames within 60 degrees (at
        least three steps) of ``at_deg``, evaluated there; R varies slowly with
        theta (eq. (R) with the stretch of eq. (lambdaa)), so the fit averages
        the per-frame noise; the curve's bend across the window is small a turn
        from contact (near the onset, where R bends most, the contact
        condition's error estimates it). The mean, with fewer than three frames
        or one angle. NaN when no measured frame lies within that window.
    """
    th = _as_1d("theta_deg", theta_deg)
    return _radius_line(th, _as_1d("R_mm", R_mm, th.size), at_deg)[0]


def _radius_line(th, R, at_deg):
    """radius_at's value and its standard error there: the line's error from its
    scatter (at the end of its data, where an onset lies, twice that of the
    mean) and its bias against a parabola, with four distinct angles or more;
    the line's scatter alone with two or three; the mean's scatter with fewer
    than three frames or one angle (NaN for one frame); NaN, NaN without a frame
    in the window."""
    ok = np.isfinite(th) & np.isfinite(R)
    th, R = th[ok], R[ok]
    if th.size == 0:
        return math.nan, math.nan
    steps = np.diff(np.unique(th))
    step = float(np.median(steps)) if steps.size else 0.0
    half = max(60.0, 3 * step)
    sel = np.abs(th - at_deg) <= half
    if not sel.any():
        return math.nan, math.nan
    t, r = th[sel], R[sel]
    if t.size < 3 or np.ptp(t) == 0:
        return (float(np.mean(r)),
                float(np.std(r, ddof=1) / math.sqrt(r.size)) if r.size > 1 else math.nan)
    # robust line: drop points more than 4 MADs off a first fit
    k, b = np.polyfit(t, r, 1)
    res = r - (k * t + b)
    mad = 1.4826 * np.median(np.abs(res)) + 1e-12
    keep = np.abs(res) <= 4 * mad
    if keep.sum() >= 3 and _distinct(t[keep]) >= 2:
        t, r = t[keep], r[keep]
        k, b = np.polyfit(t, r, 1)
    value = float(k * at_deg + b)
    # The line's error at the onset from its scatter, and its bias there: R(theta)
    # bends most just after contact (the stretch changes fastest there). A
    # parabola's value at the onset minus the line's estimates that bias; its
    # square, less the part the noise alone gives it (var q - var l, the line
    # being the parabola's nested fit), is an unbiased estimate of the squared bias.
    d = t - at_deg
    if _distinct(t) < 4:
        # no parabola to compare with: the line's scatter alone
        X = np.stack([np.ones_like(d), d], axis=1)
        s2 = float(np.sum((r - (k * t + b)) ** 2)) / (t.size - 2)
        return value, (math.sqrt(s2 * float(np.linalg.inv(X.T @ X)[0, 0])) if t.size > 2
                       else math.nan)
    X = np.stack([np.ones_like(d), d, d * d], axis=1)
    (q0, *_), rss, *_ = np.linalg.lstsq(X, r, rcond=None)
    s2 = float(rss[0]) / (t.size - 3) if rss.size and t.size > 3 else 0.0
    var_q = s2 * float(np.linalg.inv(X.T @ X)[0, 0])
    var_l = s2 * float(np.linalg.inv(X[:, :2].T @ X[:, :2])[0, 0])
    bias2 = max((float(q0) - value) ** 2 - (var_q - var_l), 0.0)
    return value, math.sqrt(var_l + bias2)
