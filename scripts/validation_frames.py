"""Save one PNG per case of the independent validation frames
(:mod:`geomtrack.validation_frames`)::

    python scripts/validation_frames.py --png /tmp/validation_png
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from geomtrack.validation_frames import _main  # noqa: E402

if __name__ == "__main__":
    _main()
