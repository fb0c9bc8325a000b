"""A fast subset of the stability sweep (geomtrack.stability) and the presets.

The full sweep and its report are ``python scripts/stability.py``
(docs/stability.md); here a few of its hardest corners run with fewer angles, and
the failures the sweep found in the model are pinned as regressions.
"""

import math
from pathlib import Path

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack import presets, stability
from geomtrack.measure import MeasureOptions

ROOT = Path(__file__).resolve().parents[1]

# (W/D0, L/L0, R0/L0): touching, nearly touching, far apart; no, tiny, large
# pre-stretch; slender and fat filaments
CORNERS = [
    ("touching", 1.14, 1e-3),
    (1.0 + 1e-12, 1.0 + 1e-12, 1e-5),
    (1.0, 1.0, 1e-2),
    (16.0, 1.14, 1e-2),
    (100.0, 3.0, 0.2),
]


@pytest.mark.parametrize("w,l,r", CORNERS)
def test_extreme_setup_passes_every_check(w, l, r):
    row = stability.check_setup(w, l, r, turns=50, n=150, samples=1)
    assert not row["error"].startswith("CRASH"), row["error"]
    failed = {k: v for k, v in row["fail"].items() if v}
    assert not failed, failed


def test_the_sweep_detects_a_torque_jump_it_is_not_told_about():
    # the checker must see the real jump of M at theta_c when it is not excused:
    # shift theta_c out of the way and the jump must be reported
    pair = stability.make_pair(16.0, 1.14, 1e-2)
    theta = stability.angle_grid(pair, 2, 100)
    sol = model.solve(pair, theta)

    class Shifted:
        def __init__(self, s):
            self.__dict__.update({k: getattr(s, k) for k in ("energy", "torque", "l_B")})
            self.theta_c = -1.0

    jumps = stability.jumps(pair, theta, Shifted(sol), "consistent")
    assert any(q == "torque" and a <= sol.theta_c <= b for q, a, b, _ in jumps)


# Regression: the sweep found the consistent-radius fixed point on a spurious root
# just after contact (lambda = 1.145 instead of 1 + 3e-13 at 1.001 theta_c, E jumping
# by 8e-3 J, M < 0); fixed by bounding s <= W sin(theta/2) in model.kinematics.
def test_fixed_point_stays_on_the_branch_of_lambda0_near_touching():
    pair = stability.make_pair(1.0 + 1e-12, 1.0 + 1e-12, 0.2)
    tc = model.theta_c(pair)
    th = tc * np.array([1.0001, 1.001, 1.003])
    sol = model.solve(pair, th)
    assert np.all(np.diff(sol.energy) >= 0)
    assert np.all(sol.torque >= 0)
    # the twist-induced stretch is of order theta^2 ~ 1e-11 here
    assert np.all(sol.stretch - pair.lambda0 < 1e-9)


def test_float32_input_agrees_with_float64_to_float32_rounding(paper_pair):
    p64 = paper_pair
    p32 = model.FilamentPair(**{k: np.float32(getattr(p64, k))
                                for k in ("R0", "L0", "L", "W", "mu")})
    th = np.radians(np.arange(1.0, 1801.0, 7.0))
    E64 = model.solve(p64, th).energy
    E32 = model.solve(p32, th.astype(np.float32)).energy
    # inputs rounded by 6e-8 relative; energy is a smooth function of them with
    # condition numbers of a few (E ~ lambda^2, lambda ~ L/L0 with L/L0 - 1 = 0.14)
    assert np.max(np.abs(E32 / E64 - 1)) < 1e-5


def test_float32_touching_is_a_clear_model_error_or_finite():
    # W = D0/sqrt(lambda0) rounded to float32 may land below the stretched diameter
    try:
        pair = stability.make_pair("touching", 1.14, 1e-2, dtype=np.float32)
    except model.ModelError as exc:
        assert "W =" in str(exc) and "overlap" in str(exc)
        return
    sol = model.solve(pair, np.linspace(0, 10, 50, dtype=np.float32))
    assert np.all(np.isfinite(sol.energy)) and np.all(sol.torque >= 0)


# --- presets ---------------------------------------------------------------------
def test_every_preset_name_resolves_and_unknown_is_an_error():
    for n in presets.PRESETS:
        assert presets.model_preset(n).name == n
        assert isinstance(presets.pipeline_preset(n).measure_options(), MeasureOptions)
    with pytest.raises(presets.PresetError, match="turbo"):
        presets.model_preset("turbo")
    with pytest.raises(presets.PresetError, match="step_deg"):
        presets.ModelPreset("x", step_deg=-1.0)
    with pytest.raises(presets.PresetError, match="workers"):
        presets.PipelinePreset("x", workers=0)


def test_default_preset_is_the_documented_default():
    assert presets.pipeline_preset("default").measure_options() == MeasureOptions()
    m = presets.model_preset("default")
    assert (m.radius, m.closed_form) == ("consistent", False)


def test_presets_are_ordered_by_angle_resolution():
    steps = [presets.model_preset(n).step_deg for n in presets.PRESETS]
    assert steps == sorted(steps, reverse=True)


def test_full_model_curve_is_model_solve(paper_pair):
    pair = paper_pair
    th = np.radians(np.arange(0.0, 1801.0, 10.0))
    E, M, lb = presets.model_curve(pair, th, preset=presets.model_preset("default"))
    s = model.solve(pair, th)
    np.testing.assert_array_equal(E, s.energy)
    np.testing.assert_array_equal(M, s.torque)


def test_closed_form_curve_before_contact_is_the_model_to_trapezoid_order(paper_pair):
    # before contact the closed-form torque is exact (straight filaments, erratum
    # corrected) and its energy the trapezoid rule on it: error ~ step^2
    pair = paper_pair
    thc = model.theta_c(pair, radius="frozen")
    cf = presets.ModelPreset("cf", step_deg=1.0, radius="frozen", closed_form=True)

    def errs(n):
        th = np.linspace(0.0, 0.95 * thc, n)
        E, M, lb = presets.model_curve(pair, th, preset=cf)
        s = model.solve(pair, th, radius="frozen")
        assert np.all(lb == 0)
        return (np.max(np.abs(M - s.torque)) / np.max(s.torque),
                np.max(np.abs(E - s.energy)) / np.max(s.energy))

    (m1, e1), (m2, e2) = errs(41), errs(81)
    assert m1 < 1e-10 and m2 < 1e-10
    assert 3.0 < e1 / e2 < 5.0


# --- the presets on the CLI --------------------------------------------------------
@pytest.mark.parametrize("flags,step", [([], 1.0), (["--fast"], 5.0), (["--precise"], 0.25),
                                        (["--fast", "--step-deg", "2"], 2.0)])
def test_model_cli_presets_set_the_angle_step(tmp_path, flags, step, capsys, paper_toml):
    from geomtrack.cli import main
    from geomtrack.curves import read_curves_csv

    out = tmp_path / "c.csv"
    assert main(["model", str(paper_toml), "--to-deg", "90", "--out", str(out)]
                + flags) == 0
    cols, _ = read_curves_csv(out)
    np.testing.assert_array_equal(cols["theta_deg"], np.arange(0.0, 90.0 + step / 2, step))


def test_model_cli_fast_and_precise_are_exclusive(capsys, paper_toml):
    from geomtrack.cli import main

    with pytest.raises(SystemExit):
        main(["model", str(paper_toml), "--fast", "--precise", "--out", "x.csv"])


@pytest.mark.parametrize("flag,name", [("--fast", "fast"), ("--precise", "precise")])
def test_measure_cli_presets_reach_the_run(tmp_path, flag, name, capsys):
    from geomtrack.cli import main
    from geomtrack.results import read_result

    fx = ROOT / "fixtures" / "paper_noisy"
    out = tmp_path / "r.h5"
    assert main(["measure", str(fx / "scene.toml"), f"{fx / 'stack.h5'}:/frames",
                 "--out", str(out), "--no-progress", flag]) == 0
    opts = read_result(out).provenance["options"]
    want = presets.pipeline_preset(name).measure_options().to_dict()
    for k, v in presets.pipeline_preset(name).options.items():
        assert opts[k] == want[k] == v


# --- model.solve(tol=...) --------------------------------------------------------
@pytest.mark.parametrize("tol", [1e-8, 1e-4, 1e-2])
def test_solve_tol_bounds_the_error_of_l_B(tol, paper_pair):
    pair = paper_pair
    th = np.radians(np.arange(0.0, 1801.0, 5.0))
    ref = model.solve(pair, th)
    s = model.solve(pair, th, tol=tol)
    # the bracket shrinks below tol times the distance to the nearer bound (<= 1/2)
    assert np.max(np.abs(s.l_B - ref.l_B)) <= tol
    # E is stationary at the minimum: its error is second order
    assert np.max(np.abs(s.energy - ref.energy)) <= tol * np.max(ref.energy)


@pytest.mark.parametrize("tol", [0.0, 1.0, -1e-6, True])
def test_solve_tol_out_of_range_is_a_model_error(tol, paper_pair):
    with pytest.raises(model.ModelError, match="tol"):
        model.solve(paper_pair, [1.0], tol=tol)


def test_solve_tol_of_the_wrong_type_is_a_type_error(paper_pair):
    with pytest.raises(TypeError, match="^tol is a str"):
        model.solve(paper_pair, [1.0], tol="1e-6")


# --- load mode and ring bundles (geomtrack.stability's load and bundle scans) --------
# (W/D_u, R0/L0, load / mu pi R0^2): near the paper (its tension is 0.74), and fat
# filaments nearly touching (the slow slender, small-load corners are the script's)
LOAD_CORNERS = [(16.0, 1e-2, 1.0), (1.02, 0.2, 1.0)]


@pytest.mark.parametrize("w,r,f", LOAD_CORNERS)
def test_load_mode_corner_passes_every_check(w, r, f):
    row = stability.check_load_setup(w, r, f, turns=20, n=20)
    assert not row["error"], row["error"]
    failed = {k: v for k, v in row["fail"].items() if v}
    assert not failed, failed


@pytest.mark.parametrize("nf,w,l,r", [(3, 1.0 + 1e-12, 1.14, 1e-2), (6, 1.02, 3.0, 0.2)])
def test_bundle_corner_passes_every_check(nf, w, l, r):
    row = stability.check_bundle_setup(nf, w, l, r, turns=20, n=20)
    assert not row["error"], row["error"]
    failed = {k: v for k, v in row["fail"].items() if v}
    assert not failed, failed


def test_every_set_up_without_a_solution_is_a_model_error_naming_its_culprit():
    rows = stability.refusals()
    assert len(rows) >= 10
    bad = [(c["case"], c["error"]) for c in rows if not c["ok"]]
    assert not bad, bad


def _fixed_force(pair, theta, L):
    """The fixed-distance reaction at clamp distance L: an independent evaluation."""
    p = model.FilamentPair(R0=pair.R0, L0=pair.L0, L=L, W=pair.W, mu=pair.mu)
    return model.solve(p, [theta]).axial_force[0]


# Regression: after many turns a fat pair's axial force falls with L far below the
# root; the secant pointed down and, clipped to the known lower end, stopped there
# (L = 1.02 L0 with F = -1.6 times the load, only a ModelWarning) instead of 1.87 L0.
def test_load_mode_after_many_turns_finds_the_root_above_a_falling_force():
    pair, load = stability.make_loaded_pair(16.0, 1e-2, 0.74)
    th = 260.0
    sol = model.solve(pair, [th], load=load)
    L = sol.L[0]
    assert abs(sol.axial_force[0] / load - 1) < 1e-9
    # independent: the fixed-distance pair there has the load as its reaction,
    # and the reaction brackets the load around it (a root, not a stall)
    assert abs(_fixed_force(pair, th, L) / load - 1) < 1e-9
    assert _fixed_force(pair, th, 0.99 * L) < load < _fixed_force(pair, th, 1.01 * L)
    assert _fixed_force(pair, th, 1.02 * pair.L0) < 0      # where it used to stop


# Regression: pairs and rings touching untwisted under their load (theta_c = 0): at
# small twist the iteration stepped to distances shorter than the filaments allow,
# where the fixed point returned forces ~1e29 times the load and torques of 1e30 N m
# (NaN for a ring of 3).
@pytest.mark.parametrize("nf", [2, 3])
def test_touching_under_load_small_twist_balances_the_load(nf):
    R0, MU = stability.R0, stability.MU
    L0, lam0 = R0 / 1e-2, 1.14
    b = model.FilamentBundle(n=nf, R0=R0, L0=L0, L=lam0 * L0,
                             W=2 * R0 / (math.sin(math.pi / nf) * math.sqrt(lam0)), mu=MU)
    load = nf * math.pi * R0 ** 2 * MU * (lam0 - lam0 ** -2)     # its own pre-stretch
    th = np.array([1e-9, 1e-6, 1e-3])
    sol = model.solve(b, th, load=load)
    for k in ("torque", "axial_force", "L", "energy"):
        assert np.all(np.isfinite(getattr(sol, k))), k
    assert np.all(np.abs(sol.axial_force / load - 1) < 1e-9)
    # independent: the clamps stay at the untwisted distance L to O(theta^2), and the
    # torque is the fixed-distance bundle's there (envelope theorem)
    np.testing.assert_allclose(sol.L, b.L, rtol=1e-6)
    fixed = model.solve(b, th).torque
    np.testing.assert_allclose(sol.torque, fixed, rtol=1e-5)


def test_frozen_radius_without_a_balancing_distance_is_a_model_error():
    # (it had wandered to L = 100 L0 with the force 2e5 times the load off)
    R0, MU = stability.R0, stability.MU
    pair = model.FilamentPair(R0=R0, L0=R0 / 0.2, L=1.14 * R0 / 0.2, W=2 * R0, mu=MU)
    with pytest.raises(model.ModelError, match="radius = 'frozen'"):
        model.solve(pair, np.linspace(0, 20, 21), load=1e-3 * stability.F_NAT,
                    radius="frozen")


# --- ring bundles in load mode (geomtrack.stability.check_bundle_load_setup) ---------
def _loaded_ring(nf, w, f):
    b, load = stability.make_loaded_bundle(nf, w, f)
    L_u = model.untwisted_length(b.equivalent_pair, load, scale=b.scale())
    return b, load, L_u


@pytest.mark.parametrize("nf,w,f", [(6, 1.02, 1e3), (3, 1.02, 1e-3)])
def test_ring_under_extreme_load_near_touching_is_finite_and_balances_the_load(nf, w, f):
    # a ring of 6 at 1.02 times its touching diameter under 1e3 mu pi R0^2
    # (lambda_u = 167), and a ring of 3 under 1e-3 mu pi R0^2; 0 to 6 turns
    b, load, L_u = _loaded_ring(nf, w, f)
    th = np.r_[0.0, 0.2, np.linspace(1, 6, 6) * stability.TURN]     # 0.2 rad: straight
    sol = model.solve(b, th, load=load)
    for k in ("energy", "torque", "l_B", "L", "axial_force", "contraction", "E_load",
              "stretch", "R", "helix_radius"):
        assert np.all(np.isfinite(getattr(sol, k))), k
    assert np.all(np.abs(sol.axial_force / load - 1) < 1e-9)
    assert np.all(sol.torque >= 0) and np.all(np.diff(sol.energy) >= 0)
    assert not sol.contact[1] and np.all(sol.contact[2:])   # theta_c = 0.4 rad
    np.testing.assert_allclose(sol.L[0], L_u, rtol=1e-12)
    np.testing.assert_allclose(sol.contraction, L_u - sol.L, rtol=0, atol=1e-12 * L_u)
    # independent: the fixed-distance ring at the solution's L has the load as its
    # reaction and the same torque (envelope theorem); and the sign of the
    # contraction is the sign of (its reaction at L_u, twisted) - load. (A bundle
    # needs L >= L0: under the small load only the straight 0.2 rad qualifies.)
    k = np.flatnonzero(sol.L >= b.L0)[-1]
    assert th[k] >= 0.2
    fx = model.solve(model.FilamentBundle(n=nf, R0=b.R0, L0=b.L0, L=float(sol.L[k]),
                                          W=b.W, mu=b.mu), [th[k]])
    assert abs(fx.axial_force[0] / load - 1) < 1e-9
    np.testing.assert_allclose(fx.torque[0], sol.torque[k], rtol=1e-9)
    at_Lu = model.solve(model.FilamentBundle(n=nf, R0=b.R0, L0=b.L0, L=L_u, W=b.W,
                                             mu=b.mu), th[1:]).axial_force
    assert np.all(np.sign(sol.contraction[1:]) == np.sign(at_Lu - load))
    if f <= 1e-3:
        # small load: the geometric shortening wins, the clamps come together
        assert np.all(sol.contraction[1:] > 0) and sol.L[-1] < b.L0
    else:
        # huge load: the twist energy mu V q0^2/(2 lambda) falls with the stretch
        # and wins: the twisted ring is longer than the untwisted one
        assert np.all(sol.contraction[1:] < 0)


def test_ring_below_its_touching_diameter_under_load_is_a_model_error_naming_w():
    b, load, L_u = _loaded_ring(5, 0.99, 1e3)
    with pytest.raises(model.ModelError, match=r"^W = .* below the diameter"):
        model.solve(b, [0.0, 1.0], load=load)


def test_ring_load_scan_corner_passes_every_check():
    row = stability.check_bundle_load_setup(4, 1.02, 10.0)
    assert not row["error"], row["error"]
    failed = {k: v for k, v in row["fail"].items() if v}
    assert not failed, failed
    assert row["miss"] < 1e-12 and row["c_min"] < 0
