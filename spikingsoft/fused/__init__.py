"""The task's inner loop fused into one C++ call per env step (CPU): see `loop.FusedLoop`."""

from .build import BuildError
from .loop import FusedLoop, unsupported_reason

__all__ = ["BuildError", "FusedLoop", "unsupported_reason"]
