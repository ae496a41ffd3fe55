"""Gaussian radial-basis functions on a tensor-product grid of centres (paper eq. 12).

The basis of eq. 12 is

    g_j(X) = c · exp(−‖X − k_j‖² / (2 h²)),   j = 1 … l,

with the centres k_j on a grid: along input k there are n_k equally spaced centres over
an interval [lo_k, hi_k] (end points included), and l = Π n_k. The paper's normaliser is
printed as c = 1/sqrt(2π h) (not the dimensionally usual (2π h²)^(−m/2)); it is kept
as printed when ``prefactor=True``.

Because the squared distance is a sum over inputs, on a tensor grid the basis factorises:

    g_j(X) = c · Π_k exp(−(X_k − k_{j,k})² / (2 h²)),

so S(X) is the Kronecker product of m small vectors (n_k values each). That costs about
l multiplications per evaluation instead of the m·l subtractions, squares and additions
plus l exponentials of the dense formula, and gives the same numbers up to rounding
(tests/test_nn_backstepping.py checks it against eq. 12 written out node by node).

Node ordering is C order with input 0 varying slowest (``numpy.meshgrid(...,
indexing="ij")``), which is also the order of :func:`numpy.kron`.

With ``normalize=True`` each input is mapped affinely from its interval to [−1, 1]
before the distance is taken, so one width means the same thing along every input
(the paper's h = 1 on raw SI inputs is almost flat along inputs whose interval is a
few hundredths wide).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class GaussianGrid:
    """Gaussian RBF basis with centres on a tensor-product grid.

    Parameters
    ----------
    intervals : array_like, shape (m, 2)
        ``[lo, hi]`` per input; ``lo < hi``.
    nodes : sequence of int, length m
        Number of centres per input (``>= 1``; one centre sits at the midpoint).
    width : float
        Gaussian width h (> 0), in the units of the inputs, or of the normalised inputs
        when ``normalize`` is true.
    prefactor : bool, optional
        Multiply by the paper's 1/sqrt(2π h). Default True.
    normalize : bool, optional
        Map each interval to [−1, 1] before evaluating. Default False.

    Notes
    -----
    :meth:`evaluate` writes into a preallocated array and returns it (a view that is
    overwritten by the next call); it allocates nothing per call.
    """

    def __init__(self, intervals: np.ndarray, nodes: Sequence[int], width: float, *,
                 prefactor: bool = True, normalize: bool = False) -> None:
        iv = np.asarray(intervals, dtype=float)
        self.m = iv.shape[0]
        self.nodes = tuple(int(n) for n in nodes)
        self.width = float(width)
        self.normalize = bool(normalize)
        self.prefactor = 1.0 / math.sqrt(2.0 * math.pi * self.width) if prefactor else 1.0
        self.size = int(np.prod(self.nodes))
        lo, hi = iv[:, 0], iv[:, 1]
        if self.normalize:
            self._scale = 2.0 / (hi - lo)
            self._shift = -lo * self._scale - 1.0  # x̄ = x·scale + shift
            lo_c, hi_c = -np.ones(self.m), np.ones(self.m)
        else:
            self._scale = np.ones(self.m)
            self._shift = np.zeros(self.m)
            lo_c, hi_c = lo, hi
        #: Centre coordinates per input (in the evaluated, possibly normalised, space).
        self.axes = [np.linspace(a, b, n) if n > 1 else np.array([0.5 * (a + b)])
                     for a, b, n in zip(lo_c, hi_c, self.nodes)]
        # All per-axis centres in one flat array; per step: gather inputs, subtract,
        # square, scale, exp -- five small ufunc calls for all axes together.
        self._flat_centres = np.concatenate(self.axes)
        self._axis_of = np.repeat(np.arange(self.m), self.nodes)
        self._xbar = np.zeros(self.m)
        self._f = np.zeros(self._flat_centres.size)
        self._neg_inv_2h2 = -1.0 / (2.0 * self.width * self.width)
        self.phi = np.zeros(self.size)
        self._plan = self._kron_plan()

    def _kron_plan(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Preallocated views for the successive Kronecker products (last one → phi).

        The axes are folded from the last to the first, each new (short) factor as the
        outer index: out[a, :] = f_k[a] · prev, so the inner loop runs over the long
        array (an inner broadcast dimension of 3 would be several times slower), and
        input 0 ends up varying slowest.
        """
        starts = np.concatenate(([0], np.cumsum(self.nodes)))
        factors = [self._f[starts[k]:starts[k + 1]] for k in range(self.m)]
        bufs = (np.zeros(self.size), np.zeros(self.size))
        plan = []
        length = self.nodes[-1]
        prev = factors[-1]
        for step, k in enumerate(range(self.m - 2, -1, -1)):
            n = self.nodes[k]
            target = self.phi if k == 0 else bufs[step % 2]
            out = target[:n * length].reshape(n, length)
            plan.append((factors[k].reshape(n, 1), prev.reshape(1, length), out))
            length *= n
            prev = target[:length]
        self._first = factors[-1]
        self._single = self.m == 1
        return plan

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        """Evaluate S(x) over all l nodes (separable product).

        Parameters
        ----------
        x : ndarray, shape (m,)
            Input vector (raw, SI).

        Returns
        -------
        ndarray, shape (l,)
            The basis; the unit's preallocated array, overwritten by the next call.
        """
        np.multiply(x, self._scale, out=self._xbar)
        np.add(self._xbar, self._shift, out=self._xbar)
        f = self._f
        np.take(self._xbar, self._axis_of, out=f)
        np.subtract(f, self._flat_centres, out=f)
        np.multiply(f, f, out=f)
        np.multiply(f, self._neg_inv_2h2, out=f)
        np.exp(f, out=f)
        # Fold the constant into the first factor folded (small) instead of a pass over l.
        np.multiply(self._first, self.prefactor, out=self._first)
        if self._single:
            self.phi[:] = self._first
        for a, b, out in self._plan:
            np.multiply(a, b, out=out)
        return self.phi

    def centres(self) -> np.ndarray:
        """Return all centres as an (l, m) array in node order (evaluated space)."""
        mesh = np.meshgrid(*self.axes, indexing="ij")
        return np.stack([g.ravel() for g in mesh], axis=1)
