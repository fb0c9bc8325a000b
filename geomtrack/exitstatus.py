"""Exit status of ``geomtrack measure`` and ``geomtrack demo``, from the result rows.

A script calling geomtrack can tell from the exit status alone whether the
result it asked for is usable:

====  =================================================================
code  meaning
====  =================================================================
0     the result was written and every frame is ``ok``
2     a usage or input error, before any work (nothing written)
3     the result was written, but some frames are not ``ok`` (the
      summary line says how many and why)
4     the result was written, but no frame in contact was measured
      ``ok``, or no theta_c was found
5     ``geomtrack demo`` only: its measurement misses the demo's stated
      accuracy targets (the summary says which)
130   interrupted (Ctrl-C)
====  =================================================================

When several apply, the larger problem wins: 4 before 5 before 3.
"""

from __future__ import annotations

import collections
import re
from dataclasses import dataclass

import numpy as np

__all__ = ["EXIT_OK", "EXIT_USAGE", "EXIT_NOT_ALL_OK", "EXIT_NOTHING_IN_CONTACT",
           "EXIT_DEMO_INACCURATE", "EXIT_INTERRUPTED", "EXIT_STATUS_HELP",
           "DEMO_EXIT_STATUS_HELP", "RunStatus",
           "status_groups", "run_status"]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_NOT_ALL_OK = 3
EXIT_NOTHING_IN_CONTACT = 4
EXIT_DEMO_INACCURATE = 5
EXIT_INTERRUPTED = 130

#: The exit status table for ``--help`` (argparse epilog; keep it plain text).
EXIT_STATUS_HELP = """\
exit status:
  0    the result was written and every frame is 'ok'
  2    usage or input error, before any work (nothing written)
  3    the result was written, but some frames are not 'ok' (the summary
       line 'not ok: ...' says how many and why)
  4    the result was written, but no frame in contact was measured 'ok',
       or no theta_c was found
  130  interrupted (Ctrl-C)"""

#: The same for ``geomtrack demo``, whose measurement is also held to its targets.
DEMO_EXIT_STATUS_HELP = EXIT_STATUS_HELP.replace("  130  ", """\
  5    the demo's measurement misses its stated accuracy targets (the
       summary's 'accuracy targets:' line says which)
  130  """)

#: Statuses whose second field (after the first ':') is part of the reason:
#: the kind of suspicion, the exception type of a failure.
_TWO_FIELDS = ("suspect", "failed")
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def _group(status):
    """The reason of a status, without what varies from frame to frame.

    ``"failed: RuntimeError: a bug"`` -> ``"failed: RuntimeError"``;
    ``"suspect: the helix ends disagree by 0.35 mm"`` -> ``"suspect: the helix
    ends disagree by N mm"``; ``"unreadable: cannot decode frame 3 ..."`` ->
    ``"unreadable"`` (the file names differ, the reason is the same).
    """
    fields = [f.strip() for f in str(status).split(":")]
    keep = 2 if fields[0] in _TWO_FIELDS and len(fields) > 1 else 1
    return _NUMBER.sub("N", ": ".join(fields[:keep]))


def status_groups(status):
    """Count the frames that are not ``ok``, by reason, most frequent first.

    Parameters
    ----------
    status : (N,) array_like of str
        The ``status`` column of a result.

    Returns
    -------
    groups : list of (str, int)
        ``(reason, number of frames)``, the reason stripped of numbers and
        frame-specific text (numbers become ``N``); ties in first-seen order.
    """
    counts = collections.Counter(_group(s) for s in np.asarray(status).astype(str)
                                 if s != "ok")
    return counts.most_common()


@dataclass(frozen=True)
class RunStatus:
    """The exit status of a measurement and the line that explains it.

    Attributes
    ----------
    code : int
        0, 3 or 4 (see the module's table).
    n_frames, n_ok : int
        Frames in the result, frames ``ok``.
    n_contact_ok : int
        Frames in contact measured ``ok``.
    theta_c_found : bool
        Whether theta_c is a finite number.
    groups : tuple of (str, int)
        :func:`status_groups` of the frames not ``ok``.
    """
    code: int
    n_frames: int
    n_ok: int
    n_contact_ok: int
    theta_c_found: bool
    groups: tuple

    def lines(self):
        """What to print: the frames not ok (how many, why) and why the status is 4.

        Returns
        -------
        lines : list of str
            Empty for status 0.
        """
        out = []
        if self.groups:
            why = ", ".join(f"{reason} ({n})" for reason, n in self.groups)
            out.append(f"not ok: {self.n_frames - self.n_ok} of {self.n_frames} frames: {why}")
        if self.n_contact_ok == 0:
            out.append("no frame in contact was measured ok")
        if not self.theta_c_found:
            out.append("no theta_c was found")
        return out


def run_status(result):
    """The exit status that a measured result earns (0, 3 or 4).

    Parameters
    ----------
    result : MeasureResult
        Anything with ``status`` (N,) str, ``contact`` (N,) bool and
        ``theta_c_deg`` (deg, NaN when not found).

    Returns
    -------
    status : RunStatus
        ``code`` 4 when no frame in contact is ``ok`` or theta_c is NaN, else
        3 when some frame is not ``ok``, else 0.
    """
    status = np.asarray(result.status).astype(str)
    ok = status == "ok"
    contact = np.asarray(result.contact, dtype=bool)
    n_contact_ok = int(np.sum(ok & contact))
    found = bool(np.isfinite(float(result.theta_c_deg)))
    groups = tuple(status_groups(status))
    if n_contact_ok == 0 or not found:
        code = EXIT_NOTHING_IN_CONTACT
    elif not ok.all():
        code = EXIT_NOT_ALL_OK
    else:
        code = EXIT_OK
    return RunStatus(code=code, n_frames=int(status.size), n_ok=int(ok.sum()),
                     n_contact_ok=n_contact_ok, theta_c_found=found, groups=groups)
