"""Benchmark model.solve against a plain per-angle loop, in one process.

The baseline is what one would write first: for every angle one
``scipy.optimize.minimize_scalar`` (bounded Brent) over l_B of the same energy
function (``model.energy_at``), and the torque by ``np.gradient`` of the energy.
Both torques are compared with a high-precision reference (mpmath, 30 digits, the
independent evaluation of ``tests/test_model_solve.py``) at a subset of the angles.

Last run (2 shared cores, load ~7)::

     angles  solve [s]  loop [s]  speed-up  err solve  err loop  err loop*
       1801     0.0438     5.817       133    2.8e-14   4.8e-05    4.8e-05
      18001     0.4277    59.659       139    4.5e-14   4.8e-07    4.8e-07

Usage::

    python scripts/bench_model.py            # 1801 and 18001 angles
    python scripts/bench_model.py --quick    # skip the 18001-angle loop (slow)
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

import geomtrack.model as model

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_model_solve import Ref  # noqa: E402  (the tests' independent reference)

PAPER = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)


def loop_baseline(pair, theta):
    """Energy by one minimize_scalar per angle, torque by np.gradient."""
    thc = model.theta_c(pair)
    E = np.empty_like(theta)
    for i, t in enumerate(theta):
        if t <= thc:
            lam, dlam = model.stretch_before_contact(pair, t)
            E[i] = model.twist_energy(pair, t, lam) + model.stretch_energy(pair, lam, dlam)
            continue
        r = minimize_scalar(lambda l: float(model.energy_at(pair, t, l)), bounds=(0.0, 1.0),
                            method="bounded", options={"xatol": 1e-10})
        E[i] = r.fun
    return E, np.gradient(E, theta)


def best_time(f, repeat):
    """Best CPU time of ``repeat`` runs (process time: fair on a shared machine)."""
    best = math.inf
    for _ in range(repeat):
        t = time.process_time()
        out = f()
        best = min(best, time.process_time() - t)
    return best, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 18001-angle loop")
    ap.add_argument("--ref-points", type=int, default=25,
                    help="angles checked against the mpmath reference (default 25)")
    args = ap.parse_args(argv)
    ref = Ref(PAPER)
    thc = model.theta_c(PAPER)
    rows = []
    for n in (1801, 18001):
        theta = np.radians(np.linspace(0.0, 1800.0, n))
        t_solve, sol = best_time(lambda: model.solve(PAPER, theta), 5)
        if n == 18001 and args.quick:
            t_loop, M_loop = math.nan, None
        else:
            t_loop, (E_loop, M_loop) = best_time(lambda: loop_baseline(PAPER, theta),
                                                 2 if n == 1801 else 1)
        # reference angles: evenly spread over the indices, away from the ends
        idx = np.unique(np.linspace(1, n - 2, args.ref_points).round().astype(int))
        M_ref = np.array([float(ref.point(float(theta[i]))[1]) for i in idx])
        scale = np.abs(M_ref).max()
        away = np.abs(theta[idx] - thc) > 2 * (theta[1] - theta[0])
        err_solve = np.abs(sol.torque[idx] - M_ref).max() / scale
        if M_loop is None:
            err_loop = err_loop_away = math.nan
        else:
            err_loop = np.abs(M_loop[idx] - M_ref).max() / scale
            err_loop_away = np.abs(M_loop[idx][away] - M_ref[away]).max() / scale
        rows.append((n, t_solve, t_loop, err_solve, err_loop, err_loop_away))
    print("paper set-up (R0 = 1.27 mm, L = 172 mm, L/L0 = 1.14, W = 40 mm), "
          "0 to 1800 deg; torque errors relative to max |M|, mpmath reference at "
          f"{args.ref_points} angles")
    print("times: best CPU seconds (process time) of 5 runs of solve, 2 (1801) or 1 "
          "(18001) of the loop")
    print(f"{'angles':>7} {'solve [s]':>10} {'loop [s]':>9} {'speed-up':>9} "
          f"{'err solve':>10} {'err loop':>9} {'err loop*':>10}")
    for n, ts, tl, es, el, ela in rows:
        print(f"{n:7d} {ts:10.4f} {tl:9.3f} {tl / ts:9.0f} {es:10.1e} {el:9.1e} "
              f"{ela:10.1e}")
    print("err loop*: the loop's error away from theta_c (np.gradient straddles the "
          "torque jump there)")


if __name__ == "__main__":
    main()
