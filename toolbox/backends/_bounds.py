"""Valid lower bounds on the QP of each binary pattern, for pruning the enumeration.

For binaries fixed at ``b``, drop every inequality row and bound and keep only the
equality rows (``lbA == ubA``) and fixed continuous variables:

    LB(b) = min  0.5 xc'P xc + (fc + Hcb b)'xc + 0.5 b'Hbb b + fb'b + c
            s.t. Ec xc = e0 - Eb b

Removing constraints can only lower the minimum, so ``LB(b)`` never exceeds the QP's
optimum: a pattern with ``LB(b) >= best cost so far`` cannot improve on it, and skipping
it keeps the enumeration exact.  With ``xc = xp(b) + Z y`` (``Z`` a null-space basis
of ``Ec``) the bound is a closed-form quadratic in ``b``, evaluated for all patterns at
once.  Where the reduced Hessian ``Z'PZ`` is singular and the gradient has a component
along its null space the relaxation is unbounded and ``LB = -inf`` (no pruning); where
the equalities cannot hold, ``LB = +inf`` (the pattern is infeasible).
"""

from __future__ import annotations

import numpy as np

from ..miqp import MIQP


class EqualityRelaxation:
    """Closed-form lower bounds ``LB(b)`` from the equality rows only.

    Parameters
    ----------
    miqp : MIQP
        The problem.
    """

    def __init__(self, miqp: MIQP) -> None:
        c, b = miqp.continuous, miqp.binary
        H, A = miqp.H, miqp.A
        P = H[np.ix_(c, c)]
        self._Hcb, self._Hbb = H[np.ix_(c, b)], H[np.ix_(b, b)]
        self._fc, self._fb, self._c = miqp.f[c], miqp.f[b], miqp.c
        self._P = P

        eq = (miqp.lbA == miqp.ubA) & np.isfinite(miqp.lbA) & np.any(A[:, c] != 0, axis=1)
        fixed = np.flatnonzero((miqp.lbx[c] == miqp.ubx[c]) & np.isfinite(miqp.lbx[c]))
        Ec = np.vstack([A[eq][:, c], np.eye(c.size)[fixed]])
        Eb = np.vstack([A[eq][:, b], np.zeros((fixed.size, b.size))])
        e0 = np.concatenate([miqp.lbA[eq], miqp.lbx[c][fixed]])

        if Ec.shape[0]:
            U, s, Vt = np.linalg.svd(Ec)
            rank = int(np.sum(s > 1e-10 * max(1.0, s.max(initial=0.0))))
        else:
            U, s, Vt = np.zeros((0, 0)), np.zeros(0), np.eye(c.size)
            rank = 0
        Ur, Vr = U[:, :rank], Vt[:rank].T
        Z = Vt[rank:].T
        pinv = Vr / s[:rank] @ Ur.T                      # Ec^+ restricted to its range
        # Particular solution xp(b) = p0 + P1 b and the residual of Ec xp = e(b).
        self._p0, self._P1 = pinv @ e0, -pinv @ Eb
        proj = np.eye(Ec.shape[0]) - Ur @ Ur.T
        self._q0, self._Q1 = proj @ e0, -proj @ Eb
        self._e_scale = 1.0 + float(np.abs(e0).max(initial=0.0))

        # Reduced Hessian and the gradient at xp in its eigenbasis: rr(b) = r0 + R1 b.
        lam, W = np.linalg.eigh(Z.T @ P @ Z) if Z.shape[1] else (np.zeros(0), Z[:0, :0])
        ZW = Z @ W
        g0 = P @ self._p0 + self._fc
        G1 = P @ self._P1 + self._Hcb
        self._r0, self._R1 = ZW.T @ g0, ZW.T @ G1
        self._g0, self._G1 = g0, G1
        tol = 1e-10 * max(1.0, float(np.abs(lam).max(initial=0.0)))
        self._curved = lam > tol
        self._inv_lam = np.where(self._curved, 1.0 / np.where(self._curved, lam, 1.0), 0.0)

    def lower_bounds(self, B: np.ndarray) -> np.ndarray:
        """Lower bound of the QP's optimal cost for each row of ``B``.

        Parameters
        ----------
        B : numpy.ndarray
            Binary patterns, shape (count, number of binaries).

        Returns
        -------
        numpy.ndarray
            Shape (count,); ``-inf`` where no finite bound is known, ``+inf`` where the
            equality rows cannot be met.
        """
        B = np.atleast_2d(np.asarray(B, float))
        Xp = self._p0 + B @ self._P1.T                    # (count, nc)
        lin = self._fc + B @ self._Hcb.T
        val = (np.sum((0.5 * (Xp @ self._P) + lin) * Xp, axis=1)
               + np.sum((0.5 * (B @ self._Hbb) + self._fb) * B, axis=1) + self._c)
        R = self._r0 + B @ self._R1.T                     # (count, reduced dim)
        val -= 0.5 * (R**2) @ self._inv_lam
        gnorm = np.linalg.norm(self._g0 + B @ self._G1.T, axis=1)
        flat = np.abs(R[:, ~self._curved]) > 1e-9 * (1.0 + gnorm)[:, None]
        val[np.any(flat, axis=1)] = -np.inf
        if self._q0.size:
            resid = np.abs(self._q0 + B @ self._Q1.T).max(axis=1)
            val[resid > 1e-6 * self._e_scale] = np.inf
        return val
