"""Synthetic torque records: the model torque with sensor noise and a slow drift."""

from __future__ import annotations

import math

import numpy as np

from .geometry import RenderError

__all__ = ["torque_record", "write_torque_csv"]


def torque_record(scene, *, noise_Nmm=None, drift_Nmm=None, seed=None):
    """A synthetic torque record: the model torque, sensor noise and a slow drift.

    Parameters
    ----------
    scene : Scene
    noise_Nmm : float, optional
        Standard deviation of the white sensor noise, N mm (default 1 % of the
        record's largest torque).
    drift_Nmm : float, optional
        Amplitude of a slow offset drift, N mm: a random smooth curve of a few
        oscillations over the record (default 0.5 % of the largest torque).
    seed : int, optional
        Default ``render.seed``.

    Returns
    -------
    theta_deg : (N,) ndarray of float, degrees
    torque_Nmm : (N,) ndarray of float, N mm
    """
    try:
        theta_deg = np.asarray(scene.angles_deg(), dtype=float)
    except ValueError as exc:
        raise RenderError(f"cannot make a torque record: {exc}") from None
    M = _model_torque_Nmm(scene, np.radians(theta_deg))
    scale = float(np.max(np.abs(M))) if M.size else 0.0
    noise = 0.01 * scale if noise_Nmm is None else float(noise_Nmm)
    drift = 0.005 * scale if drift_Nmm is None else float(drift_Nmm)
    for name, val in (("noise_Nmm", noise), ("drift_Nmm", drift)):
        if not (val >= 0) or not math.isfinite(val):
            raise RenderError(f"{name} = {val!r}: expected a non-negative number of N mm")
    if seed is None:
        r = scene.render
        seed = r.seed if r is not None else 0
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x70_8C])
    n = theta_deg.size
    s = np.linspace(0.0, 1.0, n)
    # Slow drift: three random low harmonics, zero at the start (the sensor is tared).
    k = np.arange(1, 4)
    amp = rng.normal(size=3) / k
    ph = rng.uniform(0, 2 * np.pi, size=3)
    curve = np.sum(amp[:, None] * (np.sin(np.pi * k[:, None] * s + ph[:, None])
                                   - np.sin(ph[:, None])), axis=0)
    curve = curve / max(np.max(np.abs(curve)), 1e-300)
    return theta_deg, M + noise * rng.standard_normal(n) + drift * curve


def _model_torque_Nmm(scene, theta):
    """Model torque (N mm) at theta (rad), under the scene's clamp condition (its
    load, if any): ``model.solve(...).torque`` in lab units (:mod:`geomtrack.curves`)."""
    from ..curves import model_curves_rad

    return np.asarray(model_curves_rad(scene.pair(), theta, **scene.solve_options()).torque_Nmm,
                      dtype=float)


def write_torque_csv(path, theta_deg, torque_Nmm, *, force=True):
    """Write a torque record as the scene's ``[torque]`` CSV, atomically.

    A plain CSV table (:func:`geomtrack.tables.write_table_to`) with its JSON
    sidecar (``NAME.json``: the columns, their units, the version), so that
    the record is recognised as geomtrack's (:func:`geomtrack.atomic.is_geomtrack_file`)
    and ``--force`` may replace it; the CSV itself is what
    :func:`geomtrack.comparison.read_torque_record` reads. Both files are moved
    into place together (never seen half-written).

    Parameters
    ----------
    path : path-like, ending in .csv
        Any other extension is a :class:`geomtrack.atomic.OutputError`.
    theta_deg, torque_Nmm : (N,) array_like of float
        Header ``theta_deg,torque_Nmm``, one row per sample, full precision.
    force : bool, keyword-only
        Replace existing files (the default, as this function always did); the
        ``render`` verb checks them first (:func:`geomtrack.cli.prepare_outputs`).
    """
    from pathlib import Path

    from .. import __version__
    from ..atomic import CSV_ONLY, atomic_paths, output_format, write_errors
    from ..tables import sidecar_path, write_table_to

    output_format(path, formats=CSV_ONLY, what="torque record")  # CSV text: a .csv name
    th = np.asarray(theta_deg, dtype=float).ravel()
    M = np.asarray(torque_Nmm, dtype=float).ravel()
    if th.shape != M.shape:
        raise RenderError(f"theta_deg has {th.size} values but torque_Nmm has {M.size}: "
                          "expected one torque per angle")
    path = Path(path)
    with write_errors(path), atomic_paths([path, sidecar_path(path)], force=force) as tmps:
        write_table_to(tmps[0], {"theta_deg": th, "torque_Nmm": M}, sidecar=tmps[1],
                       units={"theta_deg": "deg", "torque_Nmm": "N mm"},
                       meta={"kind": "synthetic torque record",
                             "geomtrack_version": __version__}, name=path)
    return path
