"""The README's promises: its opening commands and its Python example work."""

import re
import shutil
from pathlib import Path

import numpy as np

from conftest import coarse_paper_toml

README = Path(__file__).resolve().parent.parent / "README.md"


def _text():
    return README.read_text()


def test_readme_opens_with_the_two_commands():
    first = "\n".join(_text().splitlines()[:12])
    assert "pip install . && geomtrack demo" in first
    assert re.search(r"^pip install '\.\[test\]' && python -m pytest", first, re.M)


def test_readme_model_example_runs_and_prints_what_its_comment_says(capsys):
    block = re.search(r"## The model in Python\n\n```python\n(.*?)```", _text(), re.S)
    assert block, "README has no Python example under 'The model in Python'"
    namespace = {}
    exec(compile(block.group(1), "README.md", "exec"), namespace)
    theta_c_deg, L_B_mm, M_peak_Nmm = map(float, capsys.readouterr().out.split())
    sol, pair = namespace["sol"], namespace["pair"]
    # The printed figures are the solution's, in the units the comment promises.
    assert theta_c_deg == np.degrees(sol.theta_c)
    assert L_B_mm == 1e3 * sol.L_B[-1]
    assert M_peak_Nmm == 1e3 * sol.torque.max()
    assert abs(pair.L / pair.L0 - 1.14) < 1e-12
    # and the contact angle printed solves eq. (thetac) with eq. (lambda1), written out here
    tc = np.radians(theta_c_deg)
    lam = pair.L / pair.L0 * np.sqrt(1 + (pair.W / pair.L * np.sin(tc / 2)) ** 2)
    assert abs(pair.W * np.cos(tc / 2) - 2 * pair.R0 / np.sqrt(lam)) < 1e-12
    assert namespace["loop"].loop


def test_readme_measure_example_runs_and_prints_what_its_comments_say(tmp_path, capsys,
                                                                      monkeypatch,
                                                                      coarse_paper_png,
                                                                      unrendered_reports):
    from geomtrack.synth import read_truth

    block = re.search(r"## Measure in Python\n\n.*?```python\n(.*?)```", _text(), re.S)
    assert block, "README has no Python example under 'Measure in Python'"
    (tmp_path / "scene.toml").write_text(coarse_paper_toml())
    monkeypatch.chdir(tmp_path)
    # the scene's frames rendered once per session (write_stack(scene, "frames", fmt="png"))
    shutil.copytree(coarse_paper_png, "frames")
    truth = read_truth("frames")
    namespace = {}
    exec(compile(block.group(1), "README.md", "exec"), namespace)
    lines = capsys.readouterr().out.split("\n")
    theta_c, L_B, R = map(float, lines[0].split())
    rms = float(lines[1])
    result, comparison = namespace["result"], namespace["comparison"]
    assert (theta_c, L_B, R) == (result.theta_c_deg, result.L_B_mm[-1], result.R_mm[-1])
    # the units the comments promise: L_B in mm against the renderer's truth (0.3 mm target)
    assert abs(L_B - truth["L_B_mm"][-1]) < 0.3
    assert abs(R - truth["R_mm"][-1]) < 0.02 * truth["R_mm"][-1]
    assert rms == comparison.summary["L_B_rms_vs_model_mm"] and 0 <= rms < 0.3
    assert (tmp_path / "result.csv").is_file() and (tmp_path / "result.json").is_file()
    assert (tmp_path / "report" / "report.md").is_file()


def test_readme_model_and_synth_example_runs(capsys):
    # the second block under 'Measure in Python': the model and the synthetic frames
    # from the same namespace, on the scene of the first block
    import math

    import geomtrack

    block = re.search(r"to try the chain without a camera:\n\n```python\n(.*?)```", _text(), re.S)
    assert block, "README has no model/synth example under 'Measure in Python'"
    namespace = {"scene": _two_frame_scene()}
    exec(compile(block.group(1), "README.md", "exec"), namespace)
    theta_c = float(capsys.readouterr().out.split()[0])
    assert math.isclose(theta_c, geomtrack.model.theta_c(namespace["pair"]))
    assert 2.9 < theta_c < 3.1                       # rad: the paper's 173 degrees
    assert len(namespace["frames"]) == 2 and namespace["frames"][0].ndim >= 2
    assert {"theta_deg", "L_B_mm", "R_mm"} <= set(namespace["truth"][0])


def _two_frame_scene():
    import geomtrack

    root = Path(__file__).resolve().parents[1]
    return geomtrack.load_scene(root / "fixtures" / "lowres" / "scene.toml").replace(twist_count=2)
