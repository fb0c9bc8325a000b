"""Regenerate the rendered fixtures in ``fixtures/<name>/`` (scene.toml + stack.h5).

A command line over :mod:`geomtrack.synth.fixtures`, which holds the set (names,
scenes, what each covers) and writes one fixture; running this again rewrites them,
frames bit for bit, truth to within a few ulp (CPU-dependent last bits of libm), as
``tests/test_fixtures.py`` checks. It also writes ``README.md`` in the
output folder, the table of the set with its frames and sizes, when that folder holds
every fixture (``--only`` into a new folder writes no README).

Usage::

    python scripts/make_fixtures.py [--out fixtures] [--only NAME ...] [--list]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# The fixtures are made by this tree's code, not by an installed geomtrack.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from geomtrack.synth.fixtures import FIXTURES, write_fixture  # noqa: E402


def holds_every_fixture(out_root):
    """Whether ``out_root`` has the ``stack.h5`` of every fixture of the set."""
    return all((Path(out_root) / name / "stack.h5").is_file() for name in FIXTURES)


def write_readme(out_root):
    """``out_root/README.md``: what each fixture covers, its frames and size.

    ``out_root`` must hold every fixture (:func:`holds_every_fixture`).
    """
    import h5py

    rows = ["# Fixtures", "",
            "Rendered synthetic experiments with exact ground truth, written by",
            "`python scripts/make_fixtures.py`, which regenerates them with the frames bit",
            "for bit, truth to within a few ulp (CPU-dependent last bits of libm), as",
            "`tests/test_fixtures.py` checks. Each folder holds `scene.toml` and `stack.h5`",
            "(`/frames`, `/truth`; see `docs/render.md`).", "",
            "| fixture | covers | frames | image (px) | px/mm | MB |",
            "|---------|--------|--------|------------|-------|----|"]
    total = 0
    for name, fx in FIXTURES.items():
        what, raw = fx.description, fx.scene
        folder = Path(out_root) / name
        size = sum(p.stat().st_size for p in folder.iterdir())
        total += size
        with h5py.File(folder / "stack.h5", "r") as f:
            shape = f["frames"].shape
            dtype = f["frames"].dtype
        ppm = raw["render"]["px_per_mm"]
        size_px = " x ".join(str(k) for k in shape[1:])  # height x width [x channels]
        rows.append(f"| `{name}` | {what} | {shape[0]} | {size_px} {dtype} "
                    f"| {ppm:g} | {size / 1e6:.2f} |")
    rows += ["", f"Total: {total / 1e6:.2f} MB (budget 40 MB)."]
    (Path(out_root) / "README.md").write_text("\n".join(rows) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "fixtures"))
    ap.add_argument("--only", nargs="+", choices=sorted(FIXTURES), metavar="NAME")
    ap.add_argument("--list", action="store_true", help="list the fixtures and exit")
    ap.add_argument("--progress", action="store_true")
    args = ap.parse_args(argv)
    if args.list:
        for name, fx in FIXTURES.items():
            print(f"{name:18s} {fx.description}")
        return 0
    total = 0
    for name in args.only or FIXTURES:
        folder = write_fixture(name, args.out, progress=args.progress)
        size = sum(p.stat().st_size for p in folder.iterdir())
        total += size
        print(f"{name:18s} {size / 1e6:7.2f} MB  {folder}", flush=True)
    if not args.only:
        print(f"{'total':18s} {total / 1e6:7.2f} MB")
    # The README is the table of the whole set: written where the set is complete
    # (--only into the set's own folder rewrites it), not beside a part of it.
    if holds_every_fixture(args.out):
        write_readme(args.out)
    else:
        print(f"no README.md written: {args.out} does not hold every fixture")
    return 0


if __name__ == "__main__":
    sys.exit(main())
