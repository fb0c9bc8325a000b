"""Rerun the project's scripts and write what they print into the README.

The README's figures are never typed: each section between
``<!-- begin: NAME -->`` and ``<!-- end: NAME -->`` is replaced by the output
of the command that produces it, with the date of the run.

Usage::

    python scripts/update_readme.py                  # every section
    python scripts/update_readme.py --only demo bench_model
"""

from __future__ import annotations

import argparse
import datetime as _dt
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PY = sys.executable


def _run(cmd):
    """Run a command in the repository, return (stdout, seconds); fail loudly."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit(f"{' '.join(map(str, cmd))} failed with exit status {proc.returncode}")
    return proc.stdout, dt


def _stamp(cmd, seconds=None):
    when = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    took = "" if seconds is None else f", {seconds:.0f} s wall time"
    return f"*`{cmd}`, run {when}{took}.*\n\n"


def _markdown_tables(text):
    """The Markdown table lines of a script's output (and the lines between them)."""
    lines = text.splitlines()
    keep = [i for i, line in enumerate(lines) if line.lstrip().startswith("|")]
    if not keep:
        return "```\n" + text.strip() + "\n```"
    return "\n".join(lines[keep[0]:keep[-1] + 1])


def section_demo():
    out = Path(tempfile.mkdtemp(prefix="geomtrack-demo-"))
    try:
        text, seconds = _run(["geomtrack", "demo", "--out", str(out / "demo"), "--quiet"])
        img = ROOT / "docs" / "img"
        img.mkdir(parents=True, exist_ok=True)
        _compose(out / "demo" / "report", img / "demo_report.png")
    finally:
        shutil.rmtree(out, ignore_errors=True)
    body = "\n".join(line for line in text.splitlines()
                     if not line.startswith("report:"))
    return _stamp("geomtrack demo", seconds) + "```\n" + body.strip() + "\n```"


def _compose(report_dir, dest):
    """Put the demo's bundle-length and torque figures side by side in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    names = ["bundle_length.png", "torque.png"]
    images = [mpimg.imread(report_dir / n) for n in names]
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.6), dpi=100)
    for ax, im in zip(axes, images):
        ax.imshow(im)
        ax.axis("off")
    fig.tight_layout(pad=0.2)
    fig.savefig(dest)
    plt.close(fig)


def section_render_keys():
    text = (ROOT / "docs" / "render.md").read_text()
    m = re.search(r"^## The `\[render\]` keys\n(.*?)(?=^## )", text, re.S | re.M)
    if m is None:
        raise SystemExit("docs/render.md has no '## The `[render]` keys' section")
    return "The `[render]` keys (from [`docs/render.md`](docs/render.md)):\n" + m.group(1).rstrip()


def _summary_section(script, *args, doc):
    """Run a script that writes ``docs/<doc>``; its '## Summary' section, stamped."""
    _, seconds = _run([PY, f"scripts/{script}", *args])
    text = (ROOT / "docs" / doc).read_text()
    m = re.search(r"^## Summary\n(.*?)(?=^## )", text, re.S | re.M)
    if m is None:
        raise SystemExit(f"docs/{doc} has no '## Summary' section")
    return _stamp(" ".join(["python", f"scripts/{script}", *args]), seconds) + m.group(1).strip()


def section_validation(*flags):
    cmd = [PY, "scripts/validate_measure.py", *flags]
    _, seconds = _run(cmd)
    doc = "validation_tone.md" if flags else "validation.md"
    text = (ROOT / "docs" / doc).read_text()
    m = re.search(r"^## Results\n(.*?)(?=^## )", text, re.S | re.M)
    if m is None:
        raise SystemExit(f"docs/{doc} has no '## Results' section")
    return (_stamp(" ".join(["python scripts/validate_measure.py", *flags]), seconds)
            + _markdown_tables(m.group(1)))


def _script_section(script, *args):
    cmd = [PY, f"scripts/{script}", *args]
    text, seconds = _run(cmd)
    return _stamp(" ".join(["python", f"scripts/{script}", *args]), seconds) + \
        _markdown_tables(text)


SECTIONS = {
    "demo": section_demo,
    "render_keys": section_render_keys,
    "accuracy": lambda: _summary_section("accuracy_measure.py", "--extra", doc="accuracy.md"),
    "validation": section_validation,
    "validation_tone": lambda: section_validation("--state-tone"),
    "appearance_sweep": lambda: _summary_section("appearance_sweep.py",
                                                 doc="appearance_sweep.md"),
    "robustness": lambda: _summary_section("robustness.py", doc="robustness.md"),
    "bench_measure": lambda: _script_section("bench_measure.py"),
    "bench_model": lambda: _script_section("bench_model.py"),
    "bench_render": lambda: _script_section("bench_render.py"),
}


def replace_section(text, name, body):
    pattern = re.compile(rf"(<!-- begin: {name} -->\n).*?(<!-- end: {name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"README.md has no section '{name}'")
    return pattern.sub(lambda m: m.group(1) + body.rstrip() + "\n" + m.group(2), text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=sorted(SECTIONS), metavar="NAME",
                    help="sections to refresh: " + ", ".join(SECTIONS))
    args = ap.parse_args(argv)
    for name in args.only or list(SECTIONS):
        print(f"running section {name} ...", flush=True)
        body = SECTIONS[name]()
        README.write_text(replace_section(README.read_text(), name, body))
    return 0


if __name__ == "__main__":
    sys.exit(main())
