"""Rigorous stability certificates over speed intervals, and the exact Hopf-speed set.

Two tools behind :func:`truck_dynamics.stability.critical_speed` (the argument is
written out in ``docs/stability.md``):

:class:`LateralSystem`
    ``A(V) = A_0 + A_1 / V + V A_2`` restricted to the coordinates that the speed
    couples.  Coordinates whose rows and columns of ``K, C_0, C_1, G`` are zero off
    the diagonal and that carry no creep or gyroscopic term (the wheelset bounce
    ``z_i`` of the 10-DOF model) have speed-independent eigenvalues; they are
    classified once and removed, leaving 16 states for the 10-DOF model.
:func:`certify_nodes`
    For each node speed ``V_0`` a *forward* radius ``h+`` and a *backward* radius
    ``h-`` such that ``A(V)`` is proven Hurwitz for every ``V`` in
    ``[V_0 - h-, V_0 + h+]``.  The proof is a block Gershgorin (Feingold-Varga)
    inclusion in the real modal basis of ``A(V_0)`` with a Perron-type diagonal
    scaling; the speed dependence enters exactly through
    ``A(V) - A(V_0) = t (A_2 - A_1 / V_0^2) + t^2 w(t) A_1`` with ``t = V - V_0``,
    ``w(t) = 1 / (V_0^2 (V_0 + t))``, and the rounding of the modal transformation is
    carried along as a residual matrix.
:func:`hopf_candidates`
    Every speed ``V > 0`` at which two eigenvalues of ``A(V)`` sum to zero (this
    includes every imaginary-axis crossing): the real eigenvalues of the quadratic
    eigenvalue problem ``det(V^2 B_2 + V B_0 + B_1) = 0`` with ``B_i`` the
    bialternate products ``2 A_i (.) I`` (dimension ``n(n-1)/2``).  Exact but about
    25 times slower; used by tests and by ``critical_speed(..., method="exact")``.

numpy and scipy only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigvals as _gen_eigvals
from scipy.linalg import lapack

__all__ = ["LateralSystem", "NodeCertificates", "certify_nodes", "eigen_derivatives", "hopf_candidates",
           "bialternate", "tolerance"]

_EPS = np.finfo(float).eps
#: Real eigenvalues whose unit eigenvectors have |cos| above this are treated as one 2x2 block.
_CLUSTER_COS = 0.9
#: A complex pair whose real basis [Re x, Im x] is worse conditioned than this is orthonormalised.
_PAIR_COND = 1e3
#: Steps are limited to this fraction of the node speed (keeps the 1/V remainder bounds simple).
_MAX_REL_STEP = 0.5
#: Power steps with the fourth power of the matrix for the Perron scaling vector.
_POWER_STEPS = 10


# =========================================================================== the system
@dataclass(frozen=True)
class LateralSystem:
    """The speed-coupled part of a :class:`~truck_dynamics.model.TruckModel`.

    Attributes
    ----------
    keep : ndarray of int
        Indices (into ``model.coordinates``) of the coordinates kept.
    k : int
        Number of kept coordinates; ``A(V)`` is ``2k x 2k``.
    A0 : ndarray (2k, 2k)
        Speed-independent part ``[[0, I], [-M^-1 K, -M^-1 C_0]]``.
    mC1, mG : ndarray (k, k)
        ``-M^-1 C_1`` and ``-M^-1 G`` (lower-right blocks of ``A_1`` and ``A_2``).
    fixed_abscissa : float
        Largest real part of the eigenvalues of the removed coordinates
        (``-inf`` when none is removed).
    fixed_scale : float
        Size of the removed blocks (for the rounding tolerance of ``fixed_abscissa``).
    """

    keep: np.ndarray
    k: int
    A0: np.ndarray
    mC1: np.ndarray
    mG: np.ndarray
    fixed_abscissa: float
    fixed_scale: float

    @classmethod
    def from_model(cls, model) -> "LateralSystem":
        """Split ``model`` (cached on the model, which is immutable)."""
        cache = model._cache
        if "lateral" not in cache:
            cache["lateral"] = cls._build(model)
        return cache["lateral"]

    @classmethod
    def _build(cls, model) -> "LateralSystem":
        M, K, C0, C1, G = (np.asarray(x, dtype=float) for x in (model.M, model.K, model.C0, model.C1, model.G))
        n = M.shape[0]
        coupled = np.zeros(n, bool)
        for X in (K, C0, C1, G):
            off = (X - np.diag(np.diag(X))) != 0
            coupled |= off.any(axis=0) | off.any(axis=1)
        keep = np.flatnonzero(coupled | (np.diag(C1) != 0) | (np.diag(G) != 0))
        drop = np.setdiff1d(np.arange(n), keep)
        fixed, scale = -math.inf, 0.0
        for i in drop:      # m s^2 + c s + k = 0, independent of the speed
            roots = np.roots([M[i, i], C0[i, i], K[i, i]])
            fixed = max(fixed, float(roots.real.max()))
            scale = max(scale, abs(C0[i, i] / M[i, i]) + abs(K[i, i] / M[i, i]) + 1.0)
        k = len(keep)
        minv = 1.0 / np.diag(M)[keep]
        ix = np.ix_(keep, keep)
        A0 = np.zeros((2 * k, 2 * k))
        A0[:k, k:] = np.eye(k)
        A0[k:, :k] = -minv[:, None] * K[ix]
        A0[k:, k:] = -minv[:, None] * C0[ix]
        mC1, mG = -minv[:, None] * C1[ix], -minv[:, None] * G[ix]
        for a in (A0, mC1, mG):
            a.setflags(write=False)
        return cls(keep, k, A0, mC1, mG, fixed, scale)

    @property
    def n_states(self) -> int:
        return 2 * self.k

    def A(self, V: float) -> np.ndarray:
        """``A(V)`` of the kept coordinates."""
        A = np.array(self.A0)
        A[self.k:, self.k:] += self.mC1 / V + V * self.mG
        return A

    def A_batch(self, speeds) -> np.ndarray:
        """``A(V)`` for many speeds, shape ``(len(speeds), 2k, 2k)``."""
        V = np.asarray(speeds, dtype=float).reshape(-1, 1, 1)
        A = np.broadcast_to(self.A0, (V.shape[0],) + self.A0.shape).copy()
        A[:, self.k:, self.k:] += self.mC1 / V + V * self.mG
        return A

    def abscissa(self, V: float) -> tuple[float, float]:
        """Spectral abscissa of ``A(V)`` and its rounding tolerance (see :func:`tolerance`)."""
        A = self.A(V)
        wr, _, _, _, info = lapack.dgeev(A, compute_vl=0, compute_vr=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"dgeev failed at V={V!r} (info={info})")
        return float(wr.max()), float(tolerance(A))


def tolerance(A) -> np.ndarray:
    """Real parts below this count as zero (rounding of the eigen-solver), ``1e3 eps ||A||_1``."""
    return 1e3 * _EPS * np.abs(A).sum(axis=-2).max(axis=-1)


# =========================================================================== certificates
@dataclass
class NodeCertificates:
    """Certificates of a batch of node speeds.

    Attributes
    ----------
    speeds : ndarray (K,)
    alpha : ndarray (K,)
        Spectral abscissa of ``A(V_0)`` (kept coordinates).
    tol : ndarray (K,)
        Rounding tolerance of ``alpha``.
    h_forward, h_backward : ndarray (K,)
        Proven radii: ``A(V)`` is Hurwitz on ``[V_0 - h_backward, V_0 + h_forward]``.
        Both are ``-1`` where no certificate exists at ``V_0`` itself (unstable, or
        a margin below the rounding level).
    limit_margin, limit_slope : ndarray (K,)
        Margin and first-order rate of approach to the axis of the block that limits
        ``h_forward`` (used to aim the next node); ``slope <= 0`` means receding.
    """

    speeds: np.ndarray
    alpha: np.ndarray
    tol: np.ndarray
    h_forward: np.ndarray
    h_backward: np.ndarray
    limit_margin: np.ndarray
    limit_slope: np.ndarray

    @property
    def certified(self) -> np.ndarray:
        return self.h_forward >= 0


def _orthonormalise(X, rows, a, b):
    """Replace columns ``a, b`` of ``X[rows]`` by an orthonormal basis of their span (Gram-Schmidt)."""
    u = X[rows, :, a]
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    v = X[rows, :, b]
    for _ in range(2):
        v = v - (u * v).sum(1, keepdims=True) * u
    X[rows, :, a], X[rows, :, b] = u, v / np.linalg.norm(v, axis=1, keepdims=True)


def _decompose(A):
    """Real eigen-decompositions of a stack of matrices and their block structure.

    Complex pairs are 2x2 blocks in the basis ``[Re x, Im x]`` (orthonormalised if
    that basis is ill-conditioned); neighbouring real eigenvalues (in sorted order)
    with nearly parallel eigenvectors -- a pair about to collide -- are merged into
    one 2x2 block with an orthonormal basis.  Columns are reordered so that every
    block is contiguous: sorted real eigenvalues first, then the complex pairs.

    Returns
    -------
    wr, wi : ndarray (K, n)
        Real and imaginary parts of the eigenvalues (in the order of the columns).
    X : ndarray (K, n, n)
        The (block-)modal bases.
    second : ndarray (K, n) of bool
        ``True`` for the second member of a 2x2 block.
    """
    K, n, _ = A.shape
    wr, wi, X = np.empty((K, n)), np.empty((K, n)), np.empty((K, n, n))
    for j in range(K):
        wr[j], wi[j], _, X[j], info = lapack.dgeev(A[j], compute_vl=0, compute_vr=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"dgeev failed (info={info})")
    rows = np.arange(K)[:, None]
    key = np.where(wi == 0, wr, np.inf)             # reals sorted first; pairs keep their order
    order = np.argsort(key, axis=1, kind="stable")
    wr, wi, X = wr[rows, order], wi[rows, order], X[rows, :, order].transpose(0, 2, 1)
    second = wi < 0
    pr, pj = np.nonzero(wi > 0)
    if len(pr):
        xr, xi = X[pr, :, pj], X[pr, :, pj + 1]
        g11, g22, g12 = (xr * xr).sum(1), (xi * xi).sum(1), (xr * xi).sum(1)
        t, s = 0.5 * (g11 + g22), np.hypot(0.5 * (g11 - g22), g12)
        bad = t - s <= t / _PAIR_COND**2
        if bad.any():
            _orthonormalise(X, pr[bad], pj[bad], pj[bad] + 1)
    real = wi == 0
    cos = np.abs(np.einsum("kij,kij->kj", X[:, :, :-1], X[:, :, 1:]))
    close = (cos > _CLUSTER_COS) & real[:, :-1] & real[:, 1:]
    if close.any():
        taken = np.zeros(K, dtype=bool)
        for j in range(n - 1):                      # greedy, left to right
            pick = close[:, j] & ~taken
            if pick.any():
                r = np.flatnonzero(pick)
                _orthonormalise(X, r, np.full(len(r), j), np.full(len(r), j + 1))
                second[r, j + 1] = True
            taken = pick
    return wr, wi, X, second


def _tmax(a, b, h):
    """Largest value of ``t a + t^2 b`` over ``0 <= t <= h`` (elementwise)."""
    end = np.maximum(0.0, h * a + h * h * b)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = -a / (2 * b)
        inner = np.where((b < 0) & (ts > 0) & (ts < h), -a * a / (4 * b), 0.0)
    return np.maximum(end, inner)


def _margin2(T, Dlo, Dhi, N):
    """Lower bound of ``min_{Re z >= 0} sigma_min(C - z)`` for real 2x2 ``C``.

    ``tr C <= T``, ``det C`` in ``[Dlo, Dhi]``, ``||C||_F^2 <= N``.  On the imaginary
    axis ``sigma_min(C - i w)^2 >= |det(C - i w)|^2 / ||C - i w||_F^2
    = ((D - x)^2 + T^2 x) / (N + 2 x)`` with ``x = w^2``; the minimum over the
    right half-plane is attained on the axis (subharmonicity of the resolvent norm).
    Zero when ``C`` may have an eigenvalue with non-negative real part.
    """
    ok = (T < 0) & (Dlo > 0)
    T2 = T * T
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        def h(x, D):
            return ((D - x) ** 2 + T2 * x) / (N + 2 * x)

        def xstar(D):
            return 0.5 * (np.sqrt(np.maximum((N + 2 * D) ** 2 - 2 * T2 * N, 0.0)) - N)

        c1 = Dlo * Dlo / N
        xs = xstar(Dlo)
        c2 = np.where((xs > 0) & (xs < Dlo), h(xs, Dlo), np.inf)
        c3 = T2 * Dlo / (N + 2 * Dlo)
        xs = xstar(Dhi)
        c4 = np.where(xs > Dhi, h(xs, Dhi), np.inf)
        m2 = np.minimum(np.minimum(c1, c2), np.minimum(c3, c4))
    return np.where(ok, np.sqrt(np.maximum(m2, 0.0)), 0.0)


class _Batch:
    """Modal data of a batch of nodes, everything needed to test a radius.

    Parameters
    ----------
    A : ndarray (K, n, n)
        ``A(V_0)`` of every node.
    mC1, mG : ndarray (K, k, k) or (k, k)
        ``-M^-1 C_1`` and ``-M^-1 G`` of the node's system.
    V : ndarray (K,)
        Node speeds.
    group : ndarray (K,) of int, optional
        Search the node belongs to; certificates are skipped above the lowest
        unstable node of each search.
    """

    def __init__(self, A, mC1, mG, V, group=None):
        K, n, _ = A.shape
        k = n // 2
        wr, wi, X, second = _decompose(A)
        self.alpha_all, self.tol_all = wr.max(axis=1), tolerance(A)
        top = np.argmax(wr, axis=1)
        self.top_eigenvalue = wr[np.arange(K), top] + 1j * np.abs(wi[np.arange(K), top])
        # rows whose certificate is needed (stable nodes, not asked to be skipped)
        keep = self.alpha_all <= self.tol_all
        if group is not None:       # nodes above an unstable node of the same search are not needed
            first_unstable = np.full(group.max() + 1, np.inf)
            np.minimum.at(first_unstable, group[~keep], np.asarray(V)[~keep])
            keep &= np.asarray(V) < first_unstable[group]
        self.rows = np.flatnonzero(keep)
        sel = self.rows
        A, X, second, V = A[sel], X[sel], second[sel], np.asarray(V, float)[sel]
        if np.ndim(mC1) == 3:
            mC1, mG = mC1[sel], mG[sel]
        K = len(sel)
        self.V, self.alpha, self.tol = V, self.alpha_all[sel], self.tol_all[sel]
        blk = np.cumsum(~second, axis=1) - 1
        rows, cols = np.nonzero(~second)
        I1 = np.zeros((K, n), dtype=np.intp)
        I1[rows, blk[rows, cols]] = cols
        I2 = I1.copy()
        nxt = np.minimum(cols + 1, n - 1)
        pair = second[rows, nxt] & (cols + 1 < n)
        I2[rows[pair], blk[rows[pair], cols[pair]]] = cols[pair] + 1
        valid = np.zeros((K, n), dtype=bool)
        valid[rows, blk[rows, cols]] = True
        Y = np.linalg.inv(X)
        Z0 = Y @ A @ X
        same = blk[:, :, None] == blk[:, None, :]
        C0 = np.where(same, Z0, 0.0)
        # residual of the block diagonalisation plus a bound on the rounding of Y A X
        R = np.abs(Z0 - C0) + (4 * n * _EPS) * ((np.abs(Y) @ np.abs(A)) @ np.abs(X))
        Yl, Xl = Y[:, :, k:], X[:, k:, :]
        G1 = Yl @ mC1 @ Xl
        Gd = Yl @ mG @ Xl - G1 / (V * V)[:, None, None]
        P = (blk[:, None, :] == np.arange(n)[None, :, None]).astype(float)     # (K, nb, n)
        PT = P.transpose(0, 2, 1)
        V3 = (V ** 3)[:, None, None]
        aG1 = np.abs(G1)
        stack = np.stack([R, np.abs(Gd), aG1])
        norms = np.sqrt(P @ (stack * stack) @ PT)
        norms[:, :, np.arange(n), np.arange(n)] = 0.0
        self.Rb, self.E1b, self.E2b = norms[0], norms[1], norms[2] / V3
        diag = np.stack([np.einsum("kii->ki", M) for M in (C0, R, Gd, G1)])
        self.trC0, self.trR, self.trGd, self.trG1 = np.einsum("kbn,mkn->mkb", P, diag)
        self.valid = valid
        self.two = valid & (I1 != I2)
        r = np.arange(K)[:, None]
        ent = np.stack([C0, stack[0], stack[1], stack[2] / V3])
        ent = np.stack([ent[:, r, I1, I1], ent[:, r, I1, I2], ent[:, r, I2, I1], ent[:, r, I2, I2]], axis=-1)
        c, self.er, self.e1, self.e2 = ent
        self.ac = np.abs(c)
        self.det = c[..., 0] * c[..., 3] - c[..., 1] * c[..., 2]
        self.cnorm = np.sqrt((c * c).sum(-1))
        self.size = np.where(self.two, 2.0, 1.0)
        self.V3 = (V ** 3)[:, None]

    def results(self):
        """Per input row: ``alpha, tol, h_forward, h_backward, limit_margin, limit_slope, top_eigenvalue``.

        Rows without a certificate (unstable, or skipped) have radii ``-1``.
        """
        n_all = len(self.alpha_all)
        hf, hb = np.full(n_all, -1.0), np.full(n_all, -1.0)
        lm, ls = np.zeros(n_all), np.zeros(n_all)
        if len(self.rows):
            h, m, s = self.radii()
            hf[self.rows], hb[self.rows], lm[self.rows], ls[self.rows] = h[0], h[1], m, s
        return self.alpha_all, self.tol_all, hf, hb, lm, ls, self.top_eigenvalue

    # ------------------------------------------------------------------ bounds
    # Radii ``h`` have shape (2, K): row 0 forward (t from 0 to +h), row 1 backward (to -h).
    _SIGN = np.array([1.0, -1.0])[:, None, None]
    _WLO = np.array([2.0 / 3.0, 1.0])[:, None, None]     # bounds of w(t) V_0^3 for |t| <= V_0 / 2
    _WHI = np.array([1.0, 2.0])[:, None, None]

    def margins(self, h) -> np.ndarray:
        """Proven distance to the closed right half-plane of every block's inclusion set.

        For all ``t`` between 0 and ``+-h``, the eigenvalues of the block matrix
        ``C_b(t)`` stay at least ``margin`` away from the right half-plane in the
        sense of :func:`_margin2` (2x2 blocks) or of the disc centre (1x1 blocks).
        Shape ``(2, K, nb)``; ``inf`` for unused block slots.
        """
        h = np.asarray(h, float)[..., None]
        b = self.trG1 * np.where(self.trG1 > 0, self._WHI, self._WLO) / self.V3
        Thi = self.trC0 + self.trR + _tmax(self._SIGN * self.trGd, b, h)
        m = -Thi
        if self.two.any():
            e = self.er + h[..., None] * self.e1 + (h * h * self._WHI)[..., None] * self.e2
            c = self.ac
            dd = (c[..., 0] * e[..., 3] + c[..., 3] * e[..., 0] + c[..., 1] * e[..., 2]
                  + c[..., 2] * e[..., 1] + e[..., 0] * e[..., 3] + e[..., 1] * e[..., 2])
            N = (self.cnorm + np.sqrt((e * e).sum(-1))) ** 2
            m = np.where(self.two, _margin2(Thi, self.det - dd, self.det + dd, N), m)
        return np.where(self.valid, m, np.inf)

    def coupling(self, h) -> np.ndarray:
        """Upper bounds of the off-block norms for all ``|t| <= h``, shape ``(2, K, nb, nb)``."""
        hh = np.asarray(h, float)[..., None, None]
        return self.Rb + hh * self.E1b + (hh * hh * self._WHI[..., None]) * self.E2b

    def passes(self, h, d) -> np.ndarray:
        """Feingold-Varga test with the diagonal scaling ``d``: shape ``(2, K)`` of bool.

        Every eigenvalue lies in some block's set
        ``{z : sigma_min(C_b - z) <= sum_c ||Z_bc|| d_c / d_b}``; each set is in the
        open left half-plane when that radius is below the block's margin.
        """
        m = self.margins(h)
        r = np.einsum("...ij,...j->...i", self.coupling(h), d) / d
        return np.all((m > 0) & (r < m * (1 - 1e-9)), axis=-1)

    @staticmethod
    def _scaling(m, N):
        """Approximate right Perron vector of ``B = diag(m)^-1 N`` (the best diagonal scaling).

        Any positive vector gives a valid certificate; the Perron vector gives the
        weakest condition (spectral radius of ``B`` below 1).  Power iteration with
        ``(B + delta I)^4``, started from ``m^-1/2``.
        """
        mpos = np.where(np.isfinite(m), np.maximum(m, 1e-300), 1.0)
        B = N / mpos[..., :, None]
        n = B.shape[-1]
        idx = np.arange(n)
        B /= np.maximum(B.max(axis=(-2, -1), keepdims=True), 1e-300)
        B[..., idx, idx] += 1e-3
        B = B @ B
        B = B @ B
        d = mpos ** -0.5
        for _ in range(_POWER_STEPS):
            d = np.einsum("...ij,...j->...i", B, d)
            d /= d.max(axis=-1, keepdims=True)
        return np.maximum(d, 1e-150)

    def radii(self):
        """Largest proven forward and backward radius per node.

        A linearised estimate of the radius with a Perron scaling, the scaling
        recomputed at that radius, then the rigorous :meth:`passes` test, shrinking
        the radius where it fails.  Returns ``(h, limit_margin, limit_slope)``: ``h``
        of shape ``(2, K)`` (``-1`` where ``V_0`` itself is not certified) and the
        margin and approach rate of the block first predicted to reach the axis.
        """
        K = len(self.V)
        zero = np.zeros((2, K))
        m0 = self.margins(zero)[0]
        N0 = self.coupling(zero)[0]
        d0 = self._scaling(m0, N0)
        ok0 = np.all((m0 > 0) & (np.einsum("kij,kj->ki", N0, d0) / d0 < m0 * (1 - 1e-9)), axis=-1)
        slope = np.maximum(self._SIGN[:, :, 0][..., None] * self.trGd / self.size, 0.0)   # (2, K, nb)
        curv = np.maximum(self.trG1 / self.size, 0.0) * (2.0 / self.V3)
        with np.errstate(divide="ignore", invalid="ignore"):
            trace_re = -(self.trC0 + self.trR) / self.size
            phi = np.where(self.two, np.clip(m0 / trace_re, 0.0, 1.0), 1.0)
        s, q = phi * slope, phi * curv
        N2 = self.E2b * self._WHI[..., None]
        hcap = _MAX_REL_STEP * self.V

        def solve(d):
            r0 = np.einsum("...kij,...kj->...ki", N0, d) / d
            r1 = np.einsum("...kij,...kj->...ki", self.E1b, d) / d
            r2 = np.einsum("...kij,...kj->...ki", N2, d) / d
            a, b, c = q + r2, s + r1, m0 - r0
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                disc = np.sqrt(b * b + 4 * a * c)
                hb = np.where(b > 0, 2 * c / (b + disc), np.where(a > 0, (disc - b) / (2 * a), np.inf))
            hb = np.where(self.valid, np.where(c > 0, hb, 0.0), np.inf)
            return np.minimum(hb.min(axis=-1), hcap)

        h = solve(d0)
        for _ in range(2):      # the Perron scaling at the estimated radius, and solve again
            m1 = self.margins(h)
            d = self._scaling(np.where(m1 > 0, m1, 1e-3 * m0), self.coupling(h))
            h = np.maximum(h, solve(d))
        result = np.where(ok0, 0.0, -1.0) + np.zeros((2, 1))
        todo = ok0 & (h > 0)
        for factor in (1.0, 0.85, 0.7, 0.5, 0.3, 0.1):
            if not todo.any():
                break
            good = todo & self.passes(factor * h, d)
            result = np.where(good, factor * h, result)
            todo &= ~good
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(self.valid & (s[0] > 0), m0 / s[0], np.inf)
        lim = np.argmin(ratio, axis=1)
        rows = np.arange(K)
        return result, m0[rows, lim], s[0][rows, lim]


def certify_nodes(system: LateralSystem, speeds) -> NodeCertificates:
    """Forward and backward certified radii at each node speed.

    Parameters
    ----------
    system : LateralSystem
    speeds : array_like of float
        Node speeds [m/s], > 0.

    Returns
    -------
    NodeCertificates
    """
    V = np.atleast_1d(np.asarray(speeds, dtype=float))
    alpha, tol, hf, hb, lm, ls, _ = _Batch(system.A_batch(V), system.mC1, system.mG, V).results()
    return NodeCertificates(V, alpha, tol, hf, hb, lm, ls)


# =========================================================================== fast nodes
def eigen_derivatives(system: LateralSystem, speeds, vectors: bool = False):
    """Eigenvalues of ``A(V)`` and their speed derivatives at each node.

    ``d lambda / dV = y^H A'(V) x / (y^H x)`` with ``A'(V) = A_2 - A_1 / V^2``
    (left eigenvectors ``y^H`` the rows of ``X^-1``).

    Returns
    -------
    lam, dlam : ndarray (K, n) complex
    alpha, tol : ndarray (K,)
        Spectral abscissa and its rounding tolerance.
    X : ndarray (K, n, n) complex
        Right eigenvectors (only with ``vectors=True``).
    """
    V = np.atleast_1d(np.asarray(speeds, dtype=float))
    A = system.A_batch(V)
    K, n, _ = A.shape
    k = system.k
    wr, wi, vr = np.empty((K, n)), np.empty((K, n)), np.empty((K, n, n))
    for j in range(K):
        wr[j], wi[j], _, vr[j], info = lapack.dgeev(A[j], compute_vl=0, compute_vr=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"dgeev failed at V={V[j]!r} (info={info})")
    lam = wr + 1j * wi
    # In the real basis ``vr`` (a pair's real and imaginary parts), with ``W = vr^-1``
    # and ``G = W A'(V) vr``: ``y^H A' x`` is ``G_pp`` for a real eigenvalue and
    # ``(G_pp + G_qq) / 2 +- i (G_pq - G_qp) / 2`` for a pair ``(p, q = p + 1)``.
    # (A real inverse and real products: about a quarter of the complex ones.)
    W = np.linalg.inv(vr)
    D = system.mG - system.mC1 / (V * V)[:, None, None]
    G = (W[:, :, k:] @ D) @ vr[:, k:, :]
    dlam = np.diagonal(G, axis1=1, axis2=2).astype(complex)
    r, p = np.nonzero(wi > 0)
    re, im = 0.5 * (G[r, p, p] + G[r, p + 1, p + 1]), 0.5 * (G[r, p, p + 1] - G[r, p + 1, p])
    dlam[r, p], dlam[r, p + 1] = re + 1j * im, re - 1j * im
    if vectors:
        X = vr.astype(complex)
        X[r, :, p] = vr[r, :, p] + 1j * vr[r, :, p + 1]
        X[r, :, p + 1] = vr[r, :, p] - 1j * vr[r, :, p + 1]
        return lam, dlam, wr.max(axis=1), tolerance(A), X
    return lam, dlam, wr.max(axis=1), tolerance(A)


# =========================================================================== exact Hopf speeds
def bialternate(A) -> np.ndarray:
    """The bialternate product ``2 A (.) I`` (eigenvalues ``lambda_i + lambda_j``, ``i < j``).

    Index ``(p, q)`` with ``p > q`` in lexicographic order; Govaerts (2000), Sec. 4.4.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    p, q = np.tril_indices(n, -1)
    m = len(p)
    B = np.zeros((m, m))
    P, Q = p[:, None], q[:, None]
    R, S = p[None, :], q[None, :]
    B += np.where((R == P) & (S == Q), A[P, P] + A[Q, Q], 0.0)
    B += np.where((R == P) & (S != Q), A[Q, S], 0.0)
    B += np.where((R != P) & (S == Q), A[P, R], 0.0)
    B += np.where(R == Q, -A[P, S], 0.0)
    B += np.where(S == P, -A[Q, R], 0.0)
    return B


def hopf_candidates(system: LateralSystem, v_min: float, v_max: float, rel_imag: float = 1e-3) -> np.ndarray:
    """Speeds in ``[v_min, v_max]`` that bracket every point where two eigenvalues of ``A(V)`` sum to zero.

    ``V (2 A(V) (.) I) = V^2 B_2 + V B_0 + B_1`` is quadratic in ``V``; its singular
    points are the finite eigenvalues of a companion pencil of twice the size.
    A real root computed in floating point can come out slightly complex (a close
    pair of real roots, i.e. a narrow window, is as ill-conditioned as a double
    root), so every eigenvalue with ``|Im V| <= rel_imag |V|`` counts, together with
    the interval ``Re V -+ 2 |Im V|`` around it; extra candidates are harmless.

    Returns
    -------
    ndarray
        Sorted candidate speeds [m/s]; stability is constant between consecutive ones.
    """
    k = system.k
    n = system.n_states
    A1, A2 = np.zeros((n, n)), np.zeros((n, n))
    A1[k:, k:], A2[k:, k:] = system.mC1, system.mG
    B0, B1, B2 = bialternate(system.A0), bialternate(A1), bialternate(A2)
    m = B0.shape[0]
    Im = np.eye(m)
    L = np.block([[np.zeros((m, m)), Im], [-B1, -B0]])
    Rm = np.block([[Im, np.zeros((m, m))], [np.zeros((m, m)), B2]])
    alpha, beta = _gen_eigvals(L, Rm, check_finite=False, homogeneous_eigvals=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = alpha / beta
    ok = np.isfinite(lam) & (np.abs(lam.imag) <= rel_imag * np.abs(lam)) & (lam.real > 0)
    re, r = lam.real[ok], np.maximum(2 * np.abs(lam.imag[ok]), 1e-9 * lam.real[ok])
    v = np.sort(np.concatenate([re - r, re, re + r]))
    return v[(v >= v_min * (1 - 1e-12)) & (v <= v_max * (1 + 1e-12))]
