"""An MIQP whose arrays are views of buffers its producer holds (no copy per step).

The compiled per-step path (:class:`~toolbox.reductions.compiled.CompiledMIQP`) writes
every step's MIQP into the same preallocated arrays.  :class:`HybridMPC.solve
<toolbox.mpc.HybridMPC>` hands a backend that keeps nothing past its call (``cbnb``)
those arrays themselves, as read-only views valid until the next step, with a
:class:`HeldArrays` in ``miqp.meta["held"]`` that names their addresses, so that the
backend loads them without converting or copying.  :meth:`HeldArrays.owns` checks by
identity that the MIQP still holds exactly those views (a copy or an ``evolve`` that
replaced an array is loaded the ordinary way).
"""

from __future__ import annotations

#: The MIQP fields whose addresses :class:`HeldArrays` names, in the order of
#: ``addresses`` (then the presolve's kept-row indices, ``meta["rows"]``).
FIELDS = ("H", "f", "lbx", "ubx", "A", "lbA", "ubA")


class HeldArrays:
    """The views an MIQP was built from and the addresses of their data.

    Parameters
    ----------
    arrays : tuple of numpy.ndarray
        The views, in the order of :data:`FIELDS`, then the kept-row indices (C ints) or
        ``None``.
    addresses : tuple of int
        The address of each view's first element (the held buffers' own: a view of the
        first ``k`` rows starts where its buffer does).
    """

    __slots__ = ("arrays", "addresses")

    def __init__(self, arrays: tuple, addresses: tuple) -> None:
        self.arrays = arrays
        self.addresses = addresses

    def owns(self, miqp) -> bool:
        """True when ``miqp``'s arrays (and kept rows) are exactly these views."""
        a = self.arrays
        return (miqp.H is a[0] and miqp.f is a[1] and miqp.lbx is a[2] and miqp.ubx is a[3]
                and miqp.A is a[4] and miqp.lbA is a[5] and miqp.ubA is a[6]
                and miqp.meta.get("rows") is a[7])
