"""The error of the code export."""

from __future__ import annotations

from ..errors import HybridError


class ExportError(HybridError, RuntimeError):
    """The controller cannot be exported or built; the message names the fix."""
