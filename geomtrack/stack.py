"""Former home of the stack writer, now :mod:`geomtrack.synth.stacks`.

Kept so that ``from geomtrack.stack import write_stack, read_truth`` goes on
working; new code imports from :mod:`geomtrack.synth` (or its ``stacks`` module).
"""

from .synth.stacks import FORMATS, StackError, read_truth, truth_paths, write_stack

__all__ = ["StackError", "FORMATS", "write_stack", "read_truth", "truth_paths"]
