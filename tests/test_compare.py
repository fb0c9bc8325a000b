"""geomtrack.comparison: the residual table reports what was put into the measurement.

A measurement is built from synthetic truth (``geomtrack.synth.sequence_truth``: the
model's geometry, as the renderer draws it) and perturbed by known amounts; the
comparison must find those amounts, against the truth exactly and against the model
as an independent numpy evaluation of ``model.solve`` says.
"""

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack.comparison import (REF_CLOSED, REF_FROZEN, REF_MODEL, REF_TRUTH, CompareError,
                               compare, read_torque_csv, residual)
from geomtrack.results import MeasureResult
from geomtrack.scene import load_scene

from conftest import PAPER_TOML


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def model_truth(scene):
    """Per-frame truth of a scene, from the renderer (which draws the model's geometry)."""
    from geomtrack.synth import sequence_truth

    t = sequence_truth(scene)
    out = {k: np.asarray(t[k], dtype=float) for k in ("theta_deg", "L_B_mm", "R_mm")}
    out["contact"] = np.asarray(t["contact"]) > 0
    out["theta_c_deg"] = float(t["theta_c_deg"])
    return out


def result_from(truth, *, L_B_offset=0.0, R_noise=0.0, theta_c_shift=0.0, seed=0,
                status=None, contact=None):
    """A MeasureResult that is the truth plus known perturbations."""
    n = truth["theta_deg"].size
    rng = np.random.default_rng(seed)
    c = truth["contact"] if contact is None else contact
    noise = rng.normal(0.0, R_noise, n) if R_noise else np.zeros(n)
    L_B = np.where(c, truth["L_B_mm"] + L_B_offset, 0.0)
    R = np.where(c, np.where(np.isfinite(truth["R_mm"]), truth["R_mm"], 1.2) + noise, np.nan)
    nan = np.full(n, np.nan)
    r360 = float(np.interp(360.0, truth["theta_deg"], np.where(c, R, np.nan)))
    return MeasureResult(
        frame=np.arange(n), theta_deg=truth["theta_deg"], contact=c, L_B_mm=L_B,
        L_B_err_mm=np.where(c, 0.3, 0.0), R_mm=R, R_err_mm=np.where(c, 0.01, np.nan),
        pitch_mm=nan, z_top_mm=nan, z_bottom_mm=nan,
        status=np.array(["ok"] * n) if status is None else status,
        stages=np.array(["test"] * n),
        theta_c_deg=truth["theta_c_deg"] + theta_c_shift, theta_c_err_deg=0.1,
        theta_c_method="test", px_per_mm=15.0, R_360_mm=r360,
        provenance={"frames": "built from the model truth in tests/test_compare.py"}), noise


@pytest.fixture(scope="module")
def scene():
    return load_scene(PAPER_TOML)


@pytest.fixture(scope="module")
def truth(scene):
    return model_truth(scene)


@pytest.fixture(scope="module")
def plain(scene, truth):
    """The unperturbed measurement (the truth itself) against the model."""
    res, _ = result_from(truth)
    return res, compare(res, scene)


# --------------------------------------------------------------------------
# read_torque_csv
# --------------------------------------------------------------------------
def test_torque_csv_reads_named_columns_in_any_order(tmp_path):
    theta = np.linspace(0, 90, 7)
    torque = np.sin(np.radians(theta)) * 3.25
    lines = ["# a torque record", "note,torque_Nmm,theta_deg"]
    lines += [f"x{i}, {float(m)!r}, {float(t)!r}" for i, (t, m) in enumerate(zip(theta, torque))]
    lines.insert(4, "")
    p = tmp_path / "t.csv"
    p.write_text("\n".join(lines) + "\n")
    th, m = read_torque_csv(p)
    np.testing.assert_array_equal(th, theta)
    np.testing.assert_array_equal(m, torque)


@pytest.mark.parametrize("body, words", [
    ("theta_deg,torque_Nmm\n0,1\n1,abc\n", ["line 3", "'abc'", "torque_Nmm"]),
    ("theta_deg,torque_Nmm\n0,1\n1,nan\n", ["line 3", "'nan'"]),
    ("theta_deg,torque_Nmm\n0,1\n2\n", ["line 3", "torque_Nmm", "''"]),
    ("time,force\n0,1\n1,2\n", ["line 1", "header", "theta_deg", "--torque-columns"]),
    ("theta_furlong,torque_Nmm\n0,1\n1,2\n", ["'theta_furlong'", "unit", "'furlong'"]),
    ("theta_deg,torque (kg)\n0,1\n1,2\n", ["'torque (kg)'", "'kg'", "--torque-units"]),
    ("theta_deg,torque_Nmm\n0,1\n2,2\n1,3\n", ["line 4", "theta_deg = 1.0", "line 3"]),
    ("theta_deg,torque_Nmm\n0,1\n", ["1 data row", "at least two"]),
    ("", ["empty"]),
])
def test_torque_csv_errors_name_file_line_and_value(tmp_path, body, words):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(CompareError) as exc:
        read_torque_csv(p)
    msg = str(exc.value)
    assert str(p) in msg
    for w in words:
        assert w in msg


@pytest.mark.parametrize("header, angle_factor, torque_factor", [
    ("theta_deg,torque_Nmm", 1.0, 1.0),
    ("Theta (deg),Torque (N mm)", 1.0, 1.0),
    ("angle [rad],M [N*mm]", 180 / np.pi, 1.0),
    ("angle_rad,torque_Nm", 180 / np.pi, 1e3),
    ("twist (turns),torque (mN m)", 360.0, 1.0),
    ("theta [°],torque [N.mm]", 1.0, 1.0),
    ("THETA_DEG,TORQUE_N_MM", 1.0, 1.0),
    ("theta in deg,M in N m", 1.0, 1e3),
    ("rotation (degrees),moment (N·m)", 1.0, 1e3),
    ("theta_deg,torque_Ncm", 1.0, 10.0),
])
@pytest.mark.parametrize("delimiter", [",", ";", "\t", "  "])
def test_torque_headers_name_their_units_in_any_usual_spelling(tmp_path, header, angle_factor,
                                                               torque_factor, delimiter):
    theta = np.linspace(0.0, 2.0, 9)
    torque = 0.1 + np.sin(theta)
    if delimiter.strip() == "":
        if " " in header.replace(",", ""):
            pytest.skip("a header with spaces needs a real delimiter")
    text = "\ufeff# written by a test rig\n" + header.replace(",", delimiter) + "\n"
    text += "".join(f"{float(t)!r}{delimiter}{float(m)!r}  # sample\n"
                    for t, m in zip(theta, torque))
    p = tmp_path / "t.txt"
    p.write_text(text, encoding="utf-8")
    from geomtrack.comparison import read_torque_record

    rec = read_torque_record(p)
    np.testing.assert_allclose(rec.theta_deg, theta * angle_factor, rtol=1e-15)
    np.testing.assert_allclose(rec.torque_Nmm, torque * torque_factor, rtol=1e-15)
    assert rec.notes == ()        # every unit was written: nothing assumed


def test_torque_without_header_or_units_is_read_in_degrees_and_Nmm_with_a_note(tmp_path):
    from geomtrack.comparison import read_torque_record

    p = tmp_path / "t.csv"
    p.write_text("0 1.5\n1 2.5\n2 3.0\n")
    rec = read_torque_record(p)
    np.testing.assert_array_equal(rec.theta_deg, [0, 1, 2])
    np.testing.assert_array_equal(rec.torque_Nmm, [1.5, 2.5, 3.0])
    assert len(rec.notes) == 1 and "no header" in rec.notes[0] and "theta_deg" in rec.notes[0]
    p.write_text("angle,torque\n0,1\n1,2\n")
    rec = read_torque_record(p)
    np.testing.assert_array_equal(rec.torque_Nmm, [1, 2])
    assert len(rec.notes) == 2 and "'angle'" in rec.notes[0] and "degrees" in rec.notes[0]
    assert "'torque'" in rec.notes[1] and "N mm" in rec.notes[1]


def test_torque_columns_and_units_can_be_given(tmp_path):
    from geomtrack.comparison import read_torque_record

    p = tmp_path / "t.csv"
    p.write_text("time;pos;load\n0;0,5;12\n1;1,5;13\n2;2,5;14\n")
    rec = read_torque_record(p, columns="pos,load", units="rad,Nm")
    np.testing.assert_allclose(rec.theta_deg, np.degrees([0.5, 1.5, 2.5]), rtol=1e-15)
    np.testing.assert_allclose(rec.torque_Nmm, [12e3, 13e3, 14e3], rtol=1e-15)
    assert any("decimal comma" in n for n in rec.notes)
    p.write_text("5,0,1\n6,1,2\n")
    rec = read_torque_record(p, columns="2,3", units=("deg", "mN m"))
    np.testing.assert_array_equal(rec.theta_deg, [0, 1])
    np.testing.assert_array_equal(rec.torque_Nmm, [1, 2])
    with pytest.raises(CompareError, match="'load'"):
        read_torque_record(p, columns="pos,load")
    with pytest.raises(CompareError, match="'parsec'"):
        read_torque_record(p, columns="2,3", units="deg,parsec")


def test_torque_csv_missing_file_is_a_compare_error(tmp_path):
    with pytest.raises(CompareError, match="cannot read"):
        read_torque_csv(tmp_path / "nope.csv")


def test_torque_record_not_utf8_names_the_file_and_byte_and_a_bom_is_skipped(tmp_path):
    from geomtrack.comparison import read_torque_record

    p = tmp_path / "t.csv"
    data = b"theta_deg,torque_Nmm\n0,1\n1,\xb52\n"
    p.write_bytes(data)
    with pytest.raises(CompareError, match=r"torque record .*t\.csv is not UTF-8 text: "
                                           rf"byte 0xb5 at offset {data.index(0xb5)}\b"):
        read_torque_record(p)
    p.write_bytes(b"\xef\xbb\xbftheta_deg,torque_Nmm\n0,1\n1,2\n")
    rec = read_torque_record(p)
    np.testing.assert_array_equal(rec.torque_Nmm, [1.0, 2.0])


def test_torque_csv_reads_what_synth_writes(tmp_path, scene):
    from geomtrack import synth

    theta = np.arange(0.0, 50.0)
    torque = 0.1 * theta + 0.5
    synth.write_torque_csv(tmp_path / "t.csv", theta, torque)
    th, m = read_torque_csv(tmp_path / "t.csv")
    np.testing.assert_allclose(th, theta, rtol=1e-12)
    np.testing.assert_allclose(m, torque, rtol=1e-9)


# --------------------------------------------------------------------------
# residual
# --------------------------------------------------------------------------
def test_residual_statistics_skip_nan_and_report_the_range():
    theta = np.arange(10.0)
    expected = np.linspace(1, 2, 10)
    d = np.array([0.5, -1.0, np.nan, 2.0, 0.0, 0.25, np.nan, -0.5, 1.0, 0.0])
    r = residual("q", "ref", "mm", theta, expected + d, expected)
    ok = np.isfinite(d)
    assert r.n == ok.sum()
    assert r.rms == pytest.approx(np.sqrt(np.mean(d[ok] ** 2)), rel=1e-12)
    assert r.mean == pytest.approx(np.mean(d[ok]), rel=1e-12)
    assert r.max_abs == pytest.approx(2.0, rel=1e-12)
    assert (r.theta_min_deg, r.theta_max_deg) == (0.0, 9.0)
    empty = residual("q", "ref", "mm", theta, np.full(10, np.nan), expected)
    assert empty.n == 0 and np.isnan(empty.rms)


# --------------------------------------------------------------------------
# compare: geometry
# --------------------------------------------------------------------------
def test_L_B_offset_appears_as_that_residual(scene, truth):
    offset = 0.7
    res, _ = result_from(truth, L_B_offset=offset)
    cmp = compare(res, scene, truth=truth)
    c = truth["contact"]
    r = cmp.residual("L_B", REF_TRUTH)
    assert r.n == c.sum()
    assert r.rms == pytest.approx(offset, rel=1e-9)
    assert r.mean == pytest.approx(offset, rel=1e-9)
    assert r.max_abs == pytest.approx(offset, rel=1e-9)
    assert r.theta_min_deg == truth["theta_deg"][c].min()
    assert r.theta_max_deg == truth["theta_deg"].max()
    # Against the model: an independent evaluation on the measured frames.
    sol = model.solve(scene.pair(), np.deg2rad(truth["theta_deg"]))
    use = c | np.asarray(sol.contact)
    d = (res.L_B_mm - 1e3 * sol.L_B)[use]
    rm = cmp.residual("L_B", REF_MODEL)
    assert rm.n == use.sum()
    assert rm.rms == pytest.approx(np.sqrt(np.mean(d * d)), rel=1e-9)
    assert cmp.summary["L_B_rms_vs_model_mm"] == rm.rms
    # L_B/L in % is the same residual over L.
    assert cmp.residual("L_B/L", REF_MODEL).rms == pytest.approx(
        100 * rm.rms / scene.clamps.distance_mm, rel=1e-9)


def test_L_B_against_the_closed_form_uses_eq_LB(scene, truth, plain):
    res, cmp = plain
    # eq. (LB) written out here, in mm: frozen radius R = R0/sqrt(lambda0).
    R0, L0 = scene.filament.radius_mm, scene.filament.relaxed_length_mm
    L, W = scene.clamps.distance_mm, scene.clamps.separation_mm
    R = R0 / np.sqrt(L / L0)
    thc = 2 * np.arctan2(np.sqrt(W * W - 4 * R * R), 2 * R)
    th = np.deg2rad(truth["theta_deg"])
    Dq = np.maximum(R * (th - thc) / L, 0)
    Dw = np.sqrt(W * W - 4 * R * R) / L
    closed = L * Dq / (Dw + Dq)
    np.testing.assert_allclose(cmp.model.L_B_closed_mm, closed, rtol=1e-12, atol=1e-12)
    sol = model.solve(scene.pair(), th)
    use = truth["contact"] | np.asarray(sol.contact)
    d = (res.L_B_mm - closed)[use]
    r = cmp.residual("L_B", REF_CLOSED)
    assert r.rms == pytest.approx(np.sqrt(np.mean(d * d)), rel=1e-9)
    # The closed form freezes R and drops bend and contact: it is not the full model.
    assert r.rms > 10 * cmp.residual("L_B", REF_MODEL).rms + 1e-3


def test_R_noise_appears_as_its_rms(scene, truth):
    sigma = 0.02
    res, noise = result_from(truth, R_noise=sigma, seed=3)
    cmp = compare(res, scene, truth=truth)
    c = truth["contact"]
    r = cmp.residual("R", REF_TRUTH)
    assert r.n == c.sum()
    assert r.rms == pytest.approx(np.sqrt(np.mean(noise[c] ** 2)), rel=1e-9)
    assert r.max_abs == pytest.approx(np.max(np.abs(noise[c])), rel=1e-9)
    # R/R_360: each side over its own R_360, in percent.
    sol = model.solve(scene.pair(), np.deg2rad(truth["theta_deg"]))
    r360_model = 1e3 * float(model.solve(scene.pair(), np.array([2 * np.pi])).R[0])
    use = c & np.asarray(sol.contact)
    d = 100 * (res.R_mm / res.R_360_mm - 1e3 * sol.R / r360_model)[use]
    rr = cmp.residual("R/R_360", REF_MODEL)
    assert rr.unit == "%"
    assert rr.rms == pytest.approx(np.sqrt(np.mean(d * d)), rel=1e-9)
    assert cmp.R_360["model_mm"] == pytest.approx(r360_model, rel=1e-12)


def test_theta_c_shift_appears_as_that_difference(scene, truth):
    shift = 0.5
    res, _ = result_from(truth, theta_c_shift=shift)
    cmp = compare(res, scene, truth=truth)
    pair = scene.pair()
    tc_cons = np.degrees(model.theta_c(pair, radius="consistent"))
    tc_froz = np.degrees(model.theta_c(pair, radius="frozen"))
    s = cmp.summary
    assert s["theta_c_diff_truth_deg"] == pytest.approx(shift, abs=1e-9)
    assert s["theta_c_diff_consistent_deg"] == pytest.approx(
        truth["theta_c_deg"] + shift - tc_cons, abs=1e-9)
    assert s["theta_c_diff_frozen_deg"] == pytest.approx(
        truth["theta_c_deg"] + shift - tc_froz, abs=1e-9)
    assert s["theta_c_modes_diff_deg"] == pytest.approx(tc_cons - tc_froz, abs=1e-9)
    # The two radius modes do differ on the paper's set-up (lambda grows before contact).
    assert abs(tc_cons - tc_froz) > 1e-3
    assert cmp.residual("theta_c", REF_FROZEN).mean == pytest.approx(
        s["theta_c_diff_frozen_deg"], abs=1e-12)
    assert cmp.residual("theta_c", REF_TRUTH).rms == pytest.approx(shift, abs=1e-9)


def test_frames_not_measured_are_left_out(scene, truth):
    n = truth["theta_deg"].size
    status = np.array(["ok"] * n, dtype=object)
    bad = np.flatnonzero(truth["contact"])[[3, 10, 20]]
    status[bad] = "helix not found"
    res, _ = result_from(truth, status=status.astype(str))
    # A wild value in a failed frame must not leak into the table.
    L_B = res.L_B_mm.copy()
    L_B[bad] = 1e3
    res = MeasureResult(**{**res.__dict__, "L_B_mm": L_B})
    cmp = compare(res, scene, truth=truth)
    r = cmp.residual("L_B", REF_TRUTH)
    assert r.n == truth["contact"].sum() - bad.size
    assert r.rms == pytest.approx(0.0, abs=1e-9)
    assert cmp.summary["n_ok"] == n - bad.size


def test_contact_disagreement_counts_in_L_B(scene, truth):
    c = truth["contact"].copy()
    first = np.flatnonzero(c)[0]
    c[first - 1] = True            # measured contact one frame early, with L_B = 2 mm
    t2 = dict(truth, L_B_mm=np.where(np.arange(c.size) == first - 1, 2.0, truth["L_B_mm"]))
    res, _ = result_from(t2, contact=c)
    cmp = compare(res, scene, truth=truth)
    r = cmp.residual("L_B", REF_TRUTH)
    assert r.n == c.sum()
    assert r.max_abs == pytest.approx(2.0, rel=1e-12)
    assert cmp.summary["contact_agreement"] == pytest.approx((c.size - 1) / c.size)


def test_truth_that_does_not_match_the_frames_is_refused(scene, truth):
    res, _ = result_from(truth)
    short = {k: (v[:-1] if isinstance(v, np.ndarray) else v) for k, v in truth.items()}
    with pytest.raises(CompareError, match="frames"):
        compare(res, scene, truth=short)
    moved = dict(truth, theta_deg=truth["theta_deg"] + 0.5)
    with pytest.raises(CompareError, match="frame 0"):
        compare(res, scene, truth=moved)


def test_compare_reads_a_result_file(tmp_path, scene, truth):
    from geomtrack.results import write_result

    res, _ = result_from(truth, L_B_offset=0.25, R_noise=0.01, seed=1)
    write_result(res, tmp_path / "r.h5")
    a = compare(res, scene, truth=truth)
    b = compare(tmp_path / "r.h5", scene, truth=truth)
    for ra, rb in zip(a.residuals, b.residuals):
        assert (ra.quantity, ra.reference, ra.n) == (rb.quantity, rb.reference, rb.n)
        np.testing.assert_allclose(ra.rms, rb.rms, rtol=1e-12)


# --------------------------------------------------------------------------
# compare: torque and energy
# --------------------------------------------------------------------------
def _model_torque_Nmm(scene, theta_deg):
    return 1e3 * model.solve(scene.pair(), np.deg2rad(theta_deg)).torque


def test_torque_offset_appears_in_torque_and_energy(scene, truth):
    offset = 0.2                                   # N mm, a sensor zero error
    # Through the peak, across theta_c (where the torque jumps) and two turns on.
    theta = np.arange(0.0, 721.0)
    m = _model_torque_Nmm(scene, theta) + offset
    res, _ = result_from(truth)
    cmp = compare(res, scene, torque=(theta, m))
    r = cmp.residual("torque", REF_MODEL)
    assert r.unit == "N mm" and r.n == theta.size
    # The model's torque jumps at theta_c; a record sampled on the same angles
    # still differs from it by the offset alone.
    assert r.rms == pytest.approx(offset, rel=1e-9)
    assert r.mean == pytest.approx(offset, rel=1e-9)
    # Energy: the offset integrates to offset * theta (N mm * rad = mJ); the rest is
    # the trapezoid error of integrating the model's own torque, computed here.
    E_model = 1e3 * model.solve(scene.pair(), np.deg2rad(theta)).energy
    trap = np.concatenate([[0], np.cumsum(np.diff(np.deg2rad(theta))
                                          * 0.5 * (m[1:] + m[:-1]))])
    e = cmp.residual("energy", REF_MODEL)
    assert e.unit == "mJ"
    assert e.max_abs == pytest.approx(np.max(np.abs(trap - E_model)), rel=1e-9)
    # M = dE/dtheta, so what is left at the end is the offset's offset * theta, up to
    # the trapezoid error (largest across the torque jump at theta_c, < 1e-3 mJ here).
    assert (cmp.torque.energy_mJ - cmp.torque.model_energy_mJ)[-1] == pytest.approx(
        offset * np.deg2rad(theta[-1]), abs=2e-3)


def test_record_starting_late_shares_the_model_energy_zero(scene, truth):
    theta = np.arange(100.0, 400.0, 0.5)
    m = _model_torque_Nmm(scene, theta)
    res, _ = result_from(truth)
    cmp = compare(res, scene, torque=(theta, m))
    E0 = 1e3 * float(model.solve(scene.pair(), np.deg2rad([100.0])).energy[0])
    assert cmp.torque.energy_offset_mJ == pytest.approx(E0, rel=1e-12)
    assert cmp.torque.energy_mJ[0] == pytest.approx(E0, rel=1e-12)
    # The record starts after the torque peak: it shows no peak of its own.
    assert "M_peak_measured_Nmm" not in cmp.summary


def test_torque_from_the_scene_file_is_used(tmp_path, truth, scene, write_scene):
    theta = np.arange(0.0, 200.0)
    m = _model_torque_Nmm(scene, theta) - 0.1
    (tmp_path / "rec.csv").write_text(
        "theta_deg,torque_Nmm\n" + "".join(f"{float(t)!r},{float(v)!r}\n"
                                            for t, v in zip(theta, m)))
    path = write_scene(scene.to_dict(), torque__csv="rec.csv")
    res, _ = result_from(truth)
    cmp = compare(res, path)
    assert cmp.torque is not None and cmp.torque.source.endswith("rec.csv")
    assert cmp.residual("torque", REF_MODEL).mean == pytest.approx(-0.1, rel=1e-9)


def test_hysteresis_numbers_are_the_models(scene, plain):
    res, cmp = plain
    h = model.hysteresis(scene.pair())
    s = cmp.summary
    assert s["has_loop"]
    assert s["M_peak_model_Nmm"] == pytest.approx(1e3 * h.M_peak, rel=1e-12)
    assert s["theta_peak_model_deg"] == pytest.approx(np.degrees(h.theta_peak), rel=1e-12)
    assert s["M_min_model_Nmm"] == pytest.approx(1e3 * h.M_min, rel=1e-12)
    # Independent check on the dense curve: the peak is its maximum before contact.
    c = cmp.control
    pre = c.theta_deg < cmp.theta_c["consistent_deg"]
    assert s["M_peak_model_Nmm"] == pytest.approx(c.torque_Nmm[pre].max(), rel=1e-3)
    # Stable points rise, unstable points fall.
    dm = np.diff(c.torque_Nmm)
    mid = c.stable[1:] & c.stable[:-1]
    assert np.all(dm[mid & (c.theta_deg[1:] < c.theta_peak_deg)] > 0)
    un = ~c.stable[1:] & ~c.stable[:-1]
    assert un.any() and np.all(dm[un] < 0)


def test_measured_peak_and_minimum_are_found_in_the_record(scene, truth):
    theta = np.arange(0.0, 400.0, 0.25)
    m = _model_torque_Nmm(scene, theta)
    res, _ = result_from(truth)
    cmp = compare(res, scene, torque=(theta, m))
    s = cmp.summary
    ip = np.argmax(np.where(theta < cmp.theta_c["consistent_deg"], m, -np.inf))
    assert s["M_peak_measured_Nmm"] == m[ip]
    assert s["M_peak_measured_Nmm"] == pytest.approx(s["M_peak_model_Nmm"], rel=1e-3)
    # The record's lowest sample near contact is the model's lowest torque after the
    # peak -- M(theta_c-) when the bend and contact terms make M jump up at theta_c --
    # to within one sample's change of M.
    low = min(s["M_min_model_Nmm"], s["M_before_contact_model_Nmm"])
    assert s["M_before_contact_model_Nmm"] < s["M_min_model_Nmm"]
    assert low - 1e-9 <= s["M_min_measured_Nmm"] <= low + np.max(np.abs(np.diff(m)))
    assert abs(s["theta_min_measured_deg"] - cmp.theta_c["consistent_deg"]) < 0.5


@pytest.mark.parametrize("header, scale, words", [
    ("theta_deg,torque_Nmm", 1e-3, ["1/1000", "N m read as N mm", "--torque-units deg,Nm"]),
    ("theta_deg,torque_Nm", 1.0, ["1000 times", "N mm (or mN m) read as N m",
                                  "--torque-units deg,Nmm"]),
])
def test_a_record_off_by_a_factor_1000_is_flagged_with_the_likely_unit(tmp_path, scene, truth,
                                                                       header, scale, words):
    # the model's torque written in N m under a header that says N mm, and the
    # model's torque in N mm under a header that says N m
    theta = np.arange(0.0, 400.0, 2.0)
    m = _model_torque_Nmm(scene, theta) * scale
    p = tmp_path / "rec.csv"
    p.write_text(header + "\n" + "".join(f"{float(t)!r},{float(v)!r}\n"
                                         for t, v in zip(theta, m)))
    res, _ = result_from(truth)
    cmp = compare(res, scene, torque=p)
    flagged = [w for w in cmp.warnings if str(p) in w]
    assert len(flagged) == 1, cmp.warnings
    for w in words:
        assert w in flagged[0]
    # the right units, given explicitly, silence it and give the model's torque back
    right = "deg,Nm" if scale == 1e-3 else "deg,Nmm"
    cmp = compare(res, scene, torque=p, torque_units=right)
    assert not [w for w in cmp.warnings if "times" in w or "1/1000" in w]
    assert cmp.provenance["torque_read_as"] == {"columns": header.split(","),
                                                "units": right.split(",")}
    assert cmp.residual("torque", REF_MODEL).max_abs < 1e-9 * np.max(np.abs(m)) / scale * 1e3


def test_a_record_in_the_right_units_is_not_flagged(scene, truth):
    theta = np.arange(0.0, 400.0, 2.0)
    m = 1.3 * _model_torque_Nmm(scene, theta)     # 30 % off: a bad sensor, not a unit
    res, _ = result_from(truth)
    assert compare(res, scene, torque=(theta, m)).warnings == ()


def test_wrong_argument_types_are_type_errors(scene, truth, tmp_path):
    res, _ = result_from(truth)
    with pytest.raises(TypeError, match="scene"):
        compare(res, 42)
    with pytest.raises(TypeError, match="result"):
        compare([1, 2, 3], scene)
    with pytest.raises(TypeError, match="torque"):
        compare(res, scene, torque=3.5)
    from geomtrack.report import write_report

    with pytest.raises(TypeError, match="Comparison"):
        write_report({"summary": {}}, tmp_path / "rep")
    assert not (tmp_path / "rep").exists()


def test_bad_torque_arrays_are_refused(scene, truth):
    res, _ = result_from(truth)
    with pytest.raises(CompareError, match="same length"):
        compare(res, scene, torque=(np.arange(3.0), np.arange(2.0)))
    with pytest.raises(CompareError, match="non-decreasing"):
        compare(res, scene, torque=(np.array([0.0, 2.0, 1.0]), np.ones(3)))


def test_torque_control_branches_agree_with_invert_torque(scene, plain):
    c = plain[1].control
    pair = scene.pair()
    for frac in (0.5, 0.8):
        M = c.M_min_Nmm + frac * (c.M_peak_Nmm - c.M_min_Nmm)
        roots = model.invert_torque(pair, M / 1e3)
        th = np.degrees(roots.theta)
        # Three roots inside the loop: lower stable, unstable, upper stable.
        assert list(roots.stable) == [True, False, True]
        # The dense curve crosses M at the same angles, with the same stability.
        s = np.sign(c.torque_Nmm - M)
        cross = np.flatnonzero(s[1:] != s[:-1])
        assert cross.size == th.size
        step = np.diff(c.theta_deg).max()
        for k, (t, st) in zip(cross, zip(th, roots.stable)):
            assert abs(c.theta_deg[k] - t) <= step
            assert c.stable[k] == st and c.stable[k + 1] == st


def test_shaded_loop_area_is_the_models_dissipated_energy(scene, plain):
    c = plain[1].control
    t, m = c.loop_polygon()
    assert t.size > 10
    # Shoelace area in (deg, N mm); N mm x rad = mJ.
    area = 0.5 * abs(np.dot(t, np.roll(m, -1)) - np.dot(m, np.roll(t, -1)))
    assert np.radians(area) == pytest.approx(c.area_mJ, rel=5e-3)
    assert c.area_mJ == pytest.approx(1e3 * model.hysteresis(scene.pair()).area, rel=1e-12)


def test_model_curves_are_the_model_in_lab_units(scene):
    from geomtrack.curves import model_curves

    theta = np.linspace(0.0, 900.0, 91)
    c = model_curves(scene.pair(), theta)
    sol = model.solve(scene.pair(), np.deg2rad(theta))
    np.testing.assert_allclose(c.energy_mJ, 1e3 * sol.energy, rtol=1e-12)
    np.testing.assert_allclose(c.torque_Nmm, 1e3 * sol.torque, rtol=1e-12)
    np.testing.assert_allclose(c.L_B_mm, 1e3 * sol.L_B, rtol=1e-12)
    # the clamp distance is the scene's, and the axial force its reaction
    np.testing.assert_allclose(c.L_mm, scene.clamps.distance_mm, rtol=1e-15)
    np.testing.assert_allclose(c.axial_force_N, sol.axial_force, rtol=1e-12)
    parts = c.E_twist_mJ + c.E_stretch_mJ + c.E_bend_mJ + c.E_contact_mJ
    np.testing.assert_allclose(parts, c.energy_mJ, rtol=1e-12, atol=1e-15)
    f = c.fractions()
    total = f["twist"] + f["stretch"] + f["bend"] + f["contact"]
    np.testing.assert_allclose(total[1:], 1.0, rtol=1e-12)
    np.testing.assert_allclose(f["bend"][1:], c.E_bend_mJ[1:] / c.energy_mJ[1:], rtol=1e-12)
    assert (c.radius, c.terms, c.bending_filaments) == (
        "consistent", ("twist", "stretch", "bend", "contact"), 2)


def test_a_scene_that_differs_from_the_measured_one_is_flagged(scene, truth):
    res, _ = result_from(truth)
    assert compare(res, scene).warnings == ()
    then = scene.to_dict()
    then["filament"]["radius_mm"] = 1.30
    res2 = MeasureResult(**{**res.__dict__, "provenance": {"scene": then}})
    w = compare(res2, scene).warnings
    assert len(w) == 1 and "filament.radius_mm = 1.27" in w[0] and "1.3" in w[0]
    moved = MeasureResult(**{**res.__dict__, "theta_deg": res.theta_deg + 0.5})
    w = compare(moved, scene).warnings
    assert len(w) == 1 and w[0].startswith("frame 0:")


# --------------------------------------------------------------------------
# Cosserat rods (geomtrack.rods tables) against the model
# --------------------------------------------------------------------------
ROD_TORQUE_OFFSET = 0.25   # N mm: the rods read this much above the full model
ROD_L_B_OFFSET = 1.5       # mm: the rods' bundle this much longer where the model touches
ROD_META = {"pyelastica": "1.0.0", "elements": 40, "dt": 2.5e-6, "rate": 5.0,
            "ramp_time": 0.05, "turns": 2.0, "damping": 200.0, "filter_order": 5,
            "contact": "frictionless node-to-segment penalty", "steps": 1234}


def rods_table(scene, theta_deg, *, torque_offset=ROD_TORQUE_OFFSET,
               L_B_offset=ROD_L_B_OFFSET, meta=None):
    """A RodsResult that is the full model plus known offsets (not a simulation).

    Torque: full model + torque_offset on every row (both clamps). L_B: full model +
    L_B_offset where the model touches, 0 elsewhere; the gap is negative there.
    """
    from geomtrack.rods import RodsResult

    geo = scene.to_dict()
    sol = model.solve(scene.pair(), np.deg2rad(theta_deg))
    touch = np.asarray(sol.contact, bool)
    m = 1e3 * np.asarray(sol.torque) + torque_offset
    n = theta_deg.size
    base = {"R0_mm": geo["filament"]["radius_mm"],
            "L0_mm": geo["filament"]["relaxed_length_mm"],
            "W_mm": geo["clamps"]["separation_mm"], "L_mm": geo["clamps"]["distance_mm"]}
    return RodsResult(theta_deg=theta_deg, torque_top_Nmm=m, torque_bottom_Nmm=m + 0.01,
                      axial_force_N=np.full(n, 0.5),
                      L_B_mm=np.where(touch, 1e3 * np.asarray(sol.L_B) + L_B_offset, 0.0),
                      min_gap_mm=np.where(touch, -0.01, 0.5),
                      kinetic_energy_mJ=np.zeros(n), drag_torque_Nmm=np.full(n, 0.01),
                      meta={**ROD_META, **base, **(meta or {})})


ROD_THETA = np.arange(0.0, 721.0, 4.0)


@pytest.fixture(scope="module")
def rods_csv(scene, tmp_path_factory):
    from geomtrack.rods import write_rods_csv

    path = tmp_path_factory.mktemp("rods") / "rods.csv"
    write_rods_csv(path, rods_table(scene, ROD_THETA))
    return path


def test_rods_offset_appears_as_that_rms(scene, plain, rods_csv):
    from geomtrack.comparison import REF_RODS_FULL, REF_RODS_TWIST_STRETCH

    res, _ = plain
    cmp = compare(res, scene, rods=rods_csv)
    sol = model.solve(scene.pair(), np.deg2rad(ROD_THETA))
    touch = np.asarray(sol.contact, bool)
    t = cmp.residual("torque", REF_RODS_FULL)
    # model minus rods: the rods read high, so the bias is minus the offset
    assert t.rms == pytest.approx(ROD_TORQUE_OFFSET, rel=1e-6)
    assert t.mean == pytest.approx(-ROD_TORQUE_OFFSET, rel=1e-6)
    assert t.max_abs == pytest.approx(ROD_TORQUE_OFFSET, rel=1e-6)
    assert t.unit == "N mm" and t.n == ROD_THETA.size
    assert (t.theta_min_deg, t.theta_max_deg) == (0.0, 720.0)
    after = cmp.residual("torque after contact", REF_RODS_FULL)
    assert after.n == int(touch.sum()) and after.rms == pytest.approx(ROD_TORQUE_OFFSET,
                                                                      rel=1e-6)
    assert after.theta_min_deg == ROD_THETA[touch][0]
    lb = cmp.residual("L_B", REF_RODS_FULL)
    assert lb.unit == "mm" and lb.n == int(touch.sum())
    assert lb.rms == pytest.approx(ROD_L_B_OFFSET, rel=1e-6)
    assert lb.mean == pytest.approx(-ROD_L_B_OFFSET, rel=1e-6)
    # twist + stretch only: against an independent evaluation of the reduced model
    ts = model.solve(scene.pair(), np.deg2rad(ROD_THETA), terms=("twist", "stretch"))
    rods_m = 1e3 * np.asarray(sol.torque) + ROD_TORQUE_OFFSET
    d = 1e3 * np.asarray(ts.torque) - rods_m
    t2 = cmp.residual("torque", REF_RODS_TWIST_STRETCH)
    assert t2.rms == pytest.approx(np.sqrt(np.mean(d ** 2)), rel=1e-6)
    assert t2.max_abs == pytest.approx(np.max(np.abs(d)), rel=1e-6)
    rods_lb = np.where(touch, 1e3 * np.asarray(sol.L_B) + ROD_L_B_OFFSET, 0.0)
    ts_lb = 1e3 * np.asarray(ts.L_B)
    use = (rods_lb > 0) | (ts_lb > 0)
    d = (ts_lb - rods_lb)[use]
    lb2 = cmp.residual("L_B", REF_RODS_TWIST_STRETCH)
    assert lb2.n == int(use.sum()) and lb2.rms == pytest.approx(np.sqrt(np.mean(d ** 2)),
                                                                rel=1e-6)
    # bend and contact make the difference: the two models do differ after contact
    assert abs(t2.rms - t.rms) > 1e-3
    # summary and provenance carry the same numbers and the CSV's header
    s = cmp.summary
    assert s["rods_torque_rms_full"] == t.rms and s["rods_L_B_max_twist_stretch"] == lb2.max_abs
    assert s["theta_c_rods_deg"] == ROD_THETA[touch][0]
    assert cmp.provenance["rods"]["meta"]["elements"] == ROD_META["elements"]
    assert cmp.rods.source == str(rods_csv) and not cmp.warnings


def test_rods_rows_are_those_of_model_residuals(scene, plain, rods_csv):
    from geomtrack.comparison import REF_RODS_FULL, REF_RODS_TWIST_STRETCH
    from geomtrack.rods import model_residuals, read_rods_csv

    res, _ = plain
    cmp = compare(res, scene, rods=read_rods_csv(rods_csv))    # a RodsResult works too
    assert cmp.rods.source == "RodsResult"
    for r in model_residuals(read_rods_csv(rods_csv), scene):
        if r.quantity != "torque":
            continue       # L_B rows differ by design: the shared zeros are left out
        assert r.reference in (REF_RODS_FULL, REF_RODS_TWIST_STRETCH)
        row = cmp.residual("torque", r.reference)
        assert (row.rms, row.max_abs, row.mean, row.n) == pytest.approx(
            (r.rms, r.max_abs, r.mean, r.n), rel=1e-12)


def test_rods_how_sentence_comes_from_the_header(scene, plain, rods_csv):
    res, _ = plain
    how = compare(res, scene, rods=rods_csv).rods.how
    for words in ("40 elements per rod", "dt = 2.5e-06 s", "5.0 rad/s", "PyElastica 1.0.0",
                  "frictionless node-to-segment penalty", str(rods_csv),
                  f"{ROD_THETA.size} rows from 0 to 720 deg", "top clamp"):
        assert words in how, words


def test_rods_without_provenance_say_so(tmp_path, scene, plain):
    from geomtrack.rods import write_rods_csv

    r = rods_table(scene, ROD_THETA[:10])
    object.__setattr__(r, "meta", {})
    write_rods_csv(tmp_path / "bare.csv", r)
    how = compare(plain[0], scene, rods=tmp_path / "bare.csv").rods.how
    assert "records no provenance" in how


def test_rods_for_another_geometry_are_flagged(tmp_path, scene, plain):
    from geomtrack.rods import write_rods_csv

    write_rods_csv(tmp_path / "w41.csv", rods_table(scene, ROD_THETA, meta={"W_mm": 41.0}))
    cmp = compare(plain[0], scene, rods=tmp_path / "w41.csv")
    (w,) = cmp.warnings
    assert "W_mm = 41.0" in w and "clamps.separation_mm" in w and "40" in w


def test_without_rods_nothing_is_added(scene, plain):
    _, cmp = plain
    assert cmp.rods is None
    assert not any(r.reference.startswith("rods:") for r in cmp.residuals)
    assert "rods" not in cmp.provenance
    assert not any(k.startswith("rods_") or k == "theta_c_rods_deg" for k in cmp.summary)


_GOOD_HEADER = ("theta_deg,torque_top_Nmm,torque_bottom_Nmm,axial_force_N,L_B_mm,"
                "min_gap_mm\n")


@pytest.mark.parametrize("header, unit_Nmm, said, likely, right", [
    # unit_Nmm: N mm in one unit of the numbers written. Declared N mm: numbers 1000
    # times too large are in a unit 1000 times smaller, 1/1000 in one 1000 larger
    ("theta_deg,torque_Nmm", 1e-3, "read as N mm", "µN m (or mN mm)", "uNm"),
    ("theta_deg,torque_Nmm", 1e3, "read as N mm", "N m", "Nm"),
    # declared N m: the same two directions, from the other unit
    ("theta_deg,torque_Nm", 1.0, "read as N m", "N mm (or mN m)", "Nmm"),
    ("theta_deg,torque_Nm", 1e6, "read as N m", "kN m", "kNm"),
])
def test_the_factor_1000_hint_names_the_unit_the_values_are_in(tmp_path, scene, truth,
                                                               header, unit_Nmm, said,
                                                               likely, right):
    theta = np.arange(0.0, 400.0, 2.0)
    values = _model_torque_Nmm(scene, theta) / unit_Nmm
    p = tmp_path / "rec.csv"
    p.write_text(header + "\n" + "".join(f"{float(t)!r},{float(v)!r}\n"
                                         for t, v in zip(theta, values)))
    res, _ = result_from(truth)
    flagged = [w for w in compare(res, scene, torque=p).warnings if str(p) in w]
    assert len(flagged) == 1, flagged
    w = flagged[0]
    assert f"a torque in {likely} {said};" in w, w
    column = header.split(",")[1]
    assert f"rename the column {column!r} to torque_{right}" in w, w
    assert f"--torque-units deg,{right}" in w, w
    assert f"to {column} " not in w                 # never the header's own name
    # the same unit given with --torque-units wins over any header: no renaming offered
    declared = "deg," + column.split("_")[1]
    asked = [x for x in compare(res, scene, torque=p, torque_units=declared).warnings
             if str(p) in x and "read as" in x]
    assert len(asked) == 1 and "rename" not in asked[0], asked
    assert asked[0].endswith(f"{said}; pass --torque-units deg,{right}"), asked[0]
    # the unit the hint names reads the record as the model's torque: no warning
    cmp = compare(res, scene, torque=p, torque_units=f"deg,{right}")
    assert not [x for x in cmp.warnings if "times" in x or "1/1000" in x], cmp.warnings
    assert cmp.residual("torque", REF_MODEL).max_abs < 1e-9 * np.max(np.abs(values)) \
        * unit_Nmm


def test_a_radius_in_metres_without_a_camera_fails_compare_naming_the_key(truth):
    # a valid scene (a warning only, without a camera scale to make it an error),
    # but the model's torque control cannot be solved for it: the error names the
    # scene key and the metres, not the model's SI internals
    from geomtrack.scene import SceneWarning, scene_from_dict

    from conftest import build_raw

    with pytest.warns(SceneWarning, match="metres"):
        thin = scene_from_dict(build_raw(filament__radius_mm=0.0008, camera__px_per_mm=None))
    res, _ = result_from(truth)
    with pytest.raises(CompareError) as exc:
        compare(res, thin)
    msg = str(exc.value)
    for w in ("filament.radius_mm = 0.0008", "metres", "filament.radius_mm = 0.8",
              "clamps.separation_mm"):
        assert w in msg, msg
    assert "N m is not reached" not in msg and "\n" not in msg


@pytest.mark.parametrize("body, words", [
    ("theta_deg,torque_Nmm\n0,1\n1,2\n", ["lacks the column"]),
    (_GOOD_HEADER + "0,1,1,0.5,0,0.2\n1,x,1,0.5,0,0.2\n", ["line 3"]),
    (_GOOD_HEADER + "0,1,1,0.5,0,0.2\n1,1,1,0.5\n", ["line 3", "4 values"]),
    (_GOOD_HEADER + "0,1,1,0.5,0,0.2\n", ["1 data row"]),
    (_GOOD_HEADER + "0,1,1,0.5,0,0.2\n2,1,1,0.5,0,0.2\n1,1,1,0.5,0,0.2\n",
     ["row 2", "non-decreasing"]),
    (_GOOD_HEADER + "0,1,1,0.5,0,0.2\nnan,1,1,0.5,0,0.2\n", ["row 1", "finite"]),
    ("# only = provenance\n", ["no header line"]),
])
def test_bad_rods_csv_is_a_one_line_compare_error_naming_the_file(tmp_path, scene, plain,
                                                                   body, words):
    path = tmp_path / "bad_rods.csv"
    path.write_text(body)
    with pytest.raises(CompareError) as exc:
        compare(plain[0], scene, rods=path)
    msg = str(exc.value)
    assert str(path) in msg and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_missing_rods_csv_is_a_compare_error_and_a_wrong_type_a_type_error(tmp_path, scene,
                                                                           plain):
    with pytest.raises(CompareError, match="missing_rods.csv"):
        compare(plain[0], scene, rods=tmp_path / "missing_rods.csv")
    with pytest.raises(TypeError, match="RodsResult"):
        compare(plain[0], scene, rods=[1, 2, 3])
