"""Critical hunting speed by Lyapunov's indirect method (Lee & Cheng, Sec. 3): fast, certified, exact.

The truck is asymptotically stable at speed ``V`` when every eigenvalue of
``A(V)`` (eq 25) has a negative real part.  The critical hunting speed is the
*lowest* speed ``V > 0`` at which an eigenvalue gets a positive real part
(the paper's sentence in Sec. 3 states it the other way round).

A real eigenvalue cannot cross zero as ``V`` varies: ``det A(V) = det(M^-1 K)``
and ``K`` does not depend on ``V``.  Every loss of stability is therefore a
Hopf crossing, a pair ``+-i omega`` with ``omega > 0``, whose frequency is the
hunting frequency ``omega / 2 pi``.  The search runs on the speed-coupled
coordinates only (:class:`truck_dynamics.certificate.LateralSystem`: the bounce
``z_i`` of the 10-DOF model are decoupled and speed-independent).

Three methods (``docs/stability.md`` gives the arguments and what each proves):

``"fast"`` (default)
    Eigenvalue branches tracked over geometric nodes with their exact speed
    derivatives; the cubic Hermite interpolant of every branch's real part is
    refined wherever it could approach the axis between nodes; the crossing is
    located by secant steps on the spectral abscissa.
``"certified"``
    Intervals of speed proven Hurwitz (:mod:`truck_dynamics.certificate`) are
    chained from ``v_min`` until they reach ``v_max`` or come within a relative
    ``1e-7`` of a speed computed unstable: then no crossing lies below.
``"exact"``
    :func:`critical_speed_exact`: every speed where two eigenvalues sum to zero,
    from a quadratic eigenvalue problem of the bialternate product, then one
    stability check between consecutive candidates.

:func:`critical_speeds` evaluates many models (the certified method in
lock-step, one batch of node decompositions per round for all of them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from .certificate import LateralSystem, _Batch, eigen_derivatives, hopf_candidates
from .model import TruckModel, build_model
from .parameters import TruckParameters

__all__ = [
    "DEFAULT_SPEED_RANGE",
    "KMH",
    "spectral_abscissa",
    "eigenvalues",
    "critical_speed",
    "critical_speeds",
    "critical_speed_exact",
    "CriticalSpeedResult",
    "METHODS",
    "root_locus",
    "RootLocus",
]

#: 1 km/h in m/s.
KMH = 1.0 / 3.6
#: Default search range [m/s]: 1 m/s (3.6 km/h) to 1500 km/h.
DEFAULT_SPEED_RANGE = (1.0, 1500.0 * KMH)
#: Nodes of the first speculative batch of a search.
_GRID_POINTS = 12
#: The certified prefix must reach within this relative distance of a known unstable speed;
#: the crossing in between is then located by Brent's method on the spectral abscissa.
CERTIFY_REL_GAP = 1e-7
#: Rounds of node batches before a search gives up and falls back on the exact method.
_MAX_ROUNDS = 60
#: Rounds without progress of the cover before the exact method takes over, and nodes per round.
_MAX_STALLED = 3
_MAX_PROPOSALS = 40
#: Models per lock-step batch in :func:`critical_speeds` (32 keeps the batch arrays near cache
#: size: 6.8 ms per certified evaluation against 7.5-8.0 ms with 128).
_MODELS_PER_BATCH = 32
#: Relative distances below a located crossing of the nodes that close the proof on it.
_APPROACH = (3e-2, 3e-3, 3e-4, 3e-5)


def _as_model(model, kind="10dof") -> TruckModel:
    if isinstance(model, TruckModel):
        return model
    if model is None or isinstance(model, TruckParameters):
        return build_model(model, kind)
    raise TypeError(f"expected a TruckModel or TruckParameters, got {type(model).__name__}")


def eigenvalues(model: TruckModel, speeds) -> np.ndarray:
    """Eigenvalues of ``A(V)`` for each speed, shape ``(len(speeds), 2n)``."""
    return np.linalg.eigvals(model.A_batch(np.atleast_1d(speeds)))


def spectral_abscissa(model: TruckModel, V: float) -> float:
    """Largest real part of the eigenvalues of ``A(V)`` [1/s]."""
    return float(np.linalg.eigvals(model.A(V)).real.max())


def _check_range(v_min, v_max) -> tuple[float, float]:
    lo = DEFAULT_SPEED_RANGE[0] if v_min is None else float(v_min)
    hi = DEFAULT_SPEED_RANGE[1] if v_max is None else float(v_max)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"speed search range must satisfy 0 < v_min < v_max, got [{lo!r}, {hi!r}] m/s")
    return lo, hi


# =========================================================================== result
@dataclass
class CriticalSpeedResult:
    """Outcome of :func:`critical_speed`.

    Attributes
    ----------
    model : str
    critical_speed : float or None
        ``V_cr`` [m/s]; ``None`` when no crossing lies in the search range.
    hunting_frequency : float or None
        ``Im(lambda) / 2 pi`` of the crossing eigenvalue at ``V_cr`` [Hz].
    eigenvalue : complex or None
        The crossing eigenvalue at ``V_cr`` (real part ~ 0).
    mode : dict
        ``coordinate -> (amplitude, phase_deg)`` of the crossing mode shape,
        amplitudes in SI units (m, rad) normalised so the largest is 1,
        phases relative to that largest component (empty when not requested).
    unstable_at_all_speeds : bool
        Unstable already at the lowest speed searched.
    stable_in_search_range : bool
        No eigenvalue with a positive real part anywhere in the range.
    speed_range : tuple
        ``(v_min, v_max)`` searched [m/s].
    evaluations : int
        Eigenvalue problems solved.
    certified : bool
        ``True`` when the answer is proven: ``A(V)`` is Hurwitz on
        ``[v_min, certified_stable_to]`` and unstable just above.
    certified_stable_to : float or None
        Upper end of the proven-stable prefix [m/s].
    method : str
        ``"certified"`` or ``"exact"``.
    """

    model: str
    critical_speed: float | None
    hunting_frequency: float | None
    eigenvalue: complex | None
    mode: dict
    unstable_at_all_speeds: bool
    stable_in_search_range: bool
    speed_range: tuple
    evaluations: int = field(default=0, compare=False)
    certified: bool = field(default=True, compare=False)
    certified_stable_to: float | None = field(default=None, compare=False)
    method: str = field(default="certified", compare=False)

    @property
    def critical_speed_kmh(self) -> float | None:
        return None if self.critical_speed is None else self.critical_speed / KMH

    @property
    def status(self) -> str:
        """``"critical"``, ``"stable"`` (whole range) or ``"unstable"`` (at all speeds)."""
        if self.critical_speed is not None:
            return "critical"
        return "unstable" if self.unstable_at_all_speeds else "stable"

    def to_dict(self) -> dict:
        """JSON-ready dict (keys of ``truck-dynamics critical-speed --json``)."""
        return {
            "model": self.model,
            "critical_speed_m_s": self.critical_speed,
            "critical_speed_kmh": self.critical_speed_kmh,
            "hunting_frequency_hz": self.hunting_frequency,
            "unstable_at_all_speeds": self.unstable_at_all_speeds,
            "stable_in_search_range": self.stable_in_search_range,
            "mode": {k: [a, ph] for k, (a, ph) in self.mode.items()},
            "eigenvalue": None if self.eigenvalue is None else [self.eigenvalue.real, self.eigenvalue.imag],
            "speed_range_m_s": list(self.speed_range),
            "certified": self.certified,
            "certified_stable_to_m_s": self.certified_stable_to,
        }

    def summary(self) -> str:
        """One human-readable line."""
        lo, hi = (v / KMH for v in self.speed_range)
        if self.unstable_at_all_speeds:
            return f"{self.model}: unstable at every speed searched (already at {lo:.1f} km/h)"
        if self.stable_in_search_range:
            return f"{self.model}: stable over the whole search range {lo:.1f}-{hi:.1f} km/h (no V_cr)"
        return (f"{self.model}: V_cr = {self.critical_speed_kmh:.2f} km/h ({self.critical_speed:.3f} m/s), "
                f"hunting frequency {self.hunting_frequency:.3f} Hz")

    def plot(self, ax=None):
        """Bar chart of the critical mode shape (amplitude, phase as labels)."""
        import matplotlib.pyplot as plt

        ax = ax or plt.figure(figsize=(7, 3.5)).gca()
        names = list(self.mode)
        amps = [self.mode[k][0] for k in names]
        ax.bar(names, amps, color="tab:blue")
        for x, k in enumerate(names):
            ax.text(x, amps[x], f"{self.mode[k][1]:.0f} deg", ha="center", va="bottom", fontsize=7)
        ax.set_ylabel("normalised amplitude (SI: m, rad)")
        ax.set_title(self.summary(), fontsize=9)
        return ax


def _mode_dict(model: TruckModel, keep, x) -> dict:
    """``coordinate -> (amplitude, phase_deg)`` from the position part ``x`` of the kept coordinates.

    The removed coordinates (speed-independent, decoupled) do not take part: amplitude 0.
    """
    full = np.zeros(model.n_dof, complex)
    full[keep] = x
    ref = int(np.argmax(np.abs(full)))
    full = full / full[ref]
    return {name: (float(abs(c)), float(np.degrees(np.angle(c))) if abs(c) > 0 else 0.0)
            for name, c in zip(model.coordinates, full)}


def _mode_shape(model: TruckModel, V: float):
    """Crossing eigenvalue and mode shape just above ``V`` (full model, all coordinates)."""
    w, X = np.linalg.eig(model.A(V))
    k = int(np.argmax(w.real + 1e-12 * np.abs(w.imag)))   # of a pair, the one with Im > 0
    lam, v = complex(w[k]), X[: model.n_dof, k]
    if lam.imag < 0:
        lam, v = lam.conjugate(), v.conjugate()
    ref = int(np.argmax(np.abs(v)))
    v = v / v[ref]
    mode = {name: (float(abs(c)), float(np.degrees(np.angle(c)))) for name, c in zip(model.coordinates, v)}
    return lam, mode


# =========================================================================== the certified search
class _Search:
    """State of the certified search of one model (see the module docstring).

    ``nodes`` holds ``(V, unstable, h_backward, h_forward, limit_margin, limit_slope)``
    for every speed decomposed; ``cover`` is the end of the proven-stable prefix
    ``[lo, cover]``; ``unstable_at`` the lowest speed known to be unstable (with the
    eigenvalue of largest real part computed there).  Each round proposes nodes for
    every gap of the coverage at once, extends the speculative grid, and closes in
    on a predicted crossing, so that a search takes a handful of batched rounds.
    """

    def __init__(self, system: LateralSystem, lo: float, hi: float, first: int):
        self.sys, self.lo, self.hi = system, lo, hi
        self.nodes: list[tuple] = []
        self.cover: float | None = None
        self.unstable_at = math.inf
        self.top_eigenvalue = None
        self.evaluations = 0
        self.rounds = 0
        self.stalled = 0
        self.outcome: str | None = None     # "unstable", "stable", "critical", "fallback"
        self.root: tuple[float, float] | None = None   # (unstable_at, root of alpha below it)
        ratio = 1.2
        n = max(int(first), 2)
        self.pending = sorted(set([lo * ratio**j for j in range(n) if lo * ratio**j < hi] + [min(hi, lo * ratio**n)]))
        if system.fixed_abscissa > 1e3 * np.finfo(float).eps * system.fixed_scale:
            self.outcome = "unstable"       # a speed-independent coordinate is unstable
            self.pending = []

    def propose(self) -> list[float]:
        """Node speeds for the next round (empty when done)."""
        if self.outcome is not None:
            return []
        self.rounds += 1
        if self.rounds > _MAX_ROUNDS or not self.pending:
            self.outcome = "fallback"
            return []
        props, self.pending = self.pending, []
        return props

    def absorb(self, speeds, alpha, tol, hb, hf, lm, ls, top) -> None:
        """Take in a round of node results and decide what to do next."""
        self.evaluations += len(speeds)
        for j, V in enumerate(speeds):
            unstable = bool(alpha[j] > tol[j])
            if unstable and V < self.unstable_at:
                self.unstable_at, self.top_eigenvalue = V, top[j]
            self.nodes.append((V, unstable, hb[j], hf[j], lm[j], ls[j]))
        self.nodes.sort(key=lambda n: n[0])
        first = self.nodes[0]
        if first[0] != self.lo:
            raise AssertionError("the first node must be v_min")
        if first[1]:
            self.outcome = "unstable"
            return
        if first[3] < 0:                      # marginal at v_min: no proof possible here
            self.outcome = "fallback"
            return
        # walk the nodes: the proven prefix, the gaps behind it, the last node of each chain
        cover = virtual = self.lo + first[3]
        gaps, chain_end, last = [], first, first
        for n in self.nodes[1:]:
            V, unstable, h_b, h_f = n[:4]
            if unstable:
                break
            if h_f < 0 or V + h_f <= virtual:
                continue
            if V - h_b > virtual:
                gaps.append((virtual, V - h_b, chain_end))
            virtual = V + h_f
            chain_end = n
            if not gaps:
                cover, last = virtual, n
        previous = self.cover
        self.cover = min(cover, self.hi)
        if previous is not None and self.cover - previous <= 1e-6 * self.cover:
            self.stalled += 1
            if self.stalled >= _MAX_STALLED:    # e.g. at an eigenvalue collision: use the exact method
                self.outcome = "fallback"
                return
        else:
            self.stalled = 0
        if self.cover >= self.hi:
            self.outcome = "stable"
            return
        u = self.unstable_at
        if math.isfinite(u) and u - self.cover <= CERTIFY_REL_GAP * u:
            self.outcome = "critical"
            return
        props = []
        for a, b, n in gaps:
            props += self._fill(a, b, n)
        end = min(u, self.hi)
        if virtual < end:
            props += self._approach(virtual, end, chain_end)
        known = {n[0] for n in self.nodes}
        self.pending = sorted(v for v in set(props) if self.lo < v <= self.hi and v not in known)[:_MAX_PROPOSALS]

    @staticmethod
    def _rho(n) -> float:
        """Relative spacing suggested by a node's forward radius."""
        return min(max(n[3] / n[0], 1e-3), 0.35) if n[3] > 0 else 0.05

    def _fill(self, a: float, b: float, n) -> list[float]:
        """Nodes for the uncovered interval ``(a, b)`` that follows node ``n``."""
        step = 1.8 * self._rho(n) * a
        if b - a <= step:
            return [0.5 * (a + b)]
        k = min(int((b - a) / step) + 1, 8)
        return list(a + (b - a) * (np.arange(k) + 0.5) / k)

    @staticmethod
    def _steps(a: float, rho: float, until: float, count: int) -> list[float]:
        """Up to ``count`` nodes beyond the chain end ``a``, spaced for a relative radius ``rho``, below ``until``."""
        props, v = [], a * (1 + 0.9 * rho)
        while len(props) < count and v < until:
            props.append(v)
            v *= 1 + 1.8 * rho
        return props

    def crossing(self) -> float:
        """The root of the spectral abscissa just below ``unstable_at`` (Brent; cached)."""
        u = self.unstable_at
        if self.root is None or not (self.root[1] < u and self.root[0] >= u):
            below = [n[0] for n in self.nodes if not n[1] and n[0] < u]
            root, calls = _root_of_abscissa(self.sys, max(below + [self.cover or self.lo]), u, count=True)
            self.root = (u, root)
            self.evaluations += calls
        return self.root[1]

    def _approach(self, a: float, end: float, n) -> list[float]:
        """Nodes beyond the chain ending at ``a`` (node ``n``), towards ``end``."""
        rho = self._rho(n)
        u = self.unstable_at
        if end == u:
            # the crossing is bracketed: locate it on the spectral abscissa, then place nodes
            # just below it (the certificate closes the gap quadratically) and, if needed, an
            # unstable node just above it
            p = self.crossing()
            props = [p * (1 - d) for d in _APPROACH if p * (1 - d) > a]
            if u > p * (1 + 0.5 * CERTIFY_REL_GAP):
                props += [p * (1 + 0.1 * CERTIFY_REL_GAP), p * (1 + 0.3 * CERTIFY_REL_GAP)]
            return props or [0.5 * (a + p)]
        p = n[0] + n[4] / n[5] if n[5] > 0 else math.inf      # first-order predicted crossing
        target = min(p, end)
        g = target - a
        if math.isfinite(p) and p < end and g <= CERTIFY_REL_GAP * p:
            # at the predicted crossing: find the instability just above it
            return [p * (1 + k * CERTIFY_REL_GAP) for k in (0.5, 2, 10, 100, 1e4)] + [a * (1 + 0.9 * rho)]
        if math.isfinite(target) and 0 < g < 3 * rho * a:
            # a crossing is predicted but not yet bracketed: the usual steps up to it, and
            # probes beyond it to find an unstable node (then the branch above takes over)
            props = self._steps(a, rho, target, 6)
            if target < end:
                props += [target * 1.02, target * 1.08]
            return props or [0.5 * (a + target)]
        props = self._steps(a, rho, end, 12)
        if len(props) < 12 and end == self.hi:
            props.append(self.hi)
        return props or [0.5 * (a + end)]


def _run_round(searches: list[_Search]) -> None:
    """Decompose the proposed nodes of all searches in one batch per state dimension."""
    jobs = [(s, s.propose()) for s in searches]
    groups: dict[int, list] = {}
    for s, speeds in jobs:
        if speeds:
            groups.setdefault(s.sys.n_states, []).append((s, np.asarray(speeds, float)))
    for items in groups.values():
        V = np.concatenate([sp for _, sp in items])
        A = np.concatenate([s.sys.A_batch(sp) for s, sp in items])
        if len({id(s.sys) for s, _ in items}) == 1:
            mC1, mG = items[0][0].sys.mC1, items[0][0].sys.mG
        else:
            mC1 = np.concatenate([np.broadcast_to(s.sys.mC1, (len(sp),) + s.sys.mC1.shape) for s, sp in items])
            mG = np.concatenate([np.broadcast_to(s.sys.mG, (len(sp),) + s.sys.mG.shape) for s, sp in items])
        group = np.concatenate([np.full(len(sp), g) for g, (_, sp) in enumerate(items)])
        alpha, tol, hf, hb, lm, ls, top = _Batch(A, mC1, mG, V, group).results()
        i = 0
        for s, sp in items:
            j = slice(i, i + len(sp))
            s.absorb(sp, alpha[j], tol[j], hb[j], hf[j], lm[j], ls[j], top[j])
            i += len(sp)


def _finish(s: _Search, model: TruckModel, with_mode: bool) -> CriticalSpeedResult:
    base = dict(model=model.kind, speed_range=(s.lo, s.hi), evaluations=s.evaluations)
    if s.outcome == "fallback":
        r = critical_speed_exact(model, s.lo, s.hi, with_mode=with_mode)
        r.evaluations += s.evaluations
        return r
    if s.outcome == "unstable":
        return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                                   unstable_at_all_speeds=True, stable_in_search_range=False,
                                   certified_stable_to=None, **base)
    if s.outcome == "stable":
        return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                                   unstable_at_all_speeds=False, stable_in_search_range=True,
                                   certified_stable_to=s.hi, **base)
    vc = s.crossing()
    if not s.cover <= vc <= s.unstable_at:
        vc = _root_of_abscissa(s.sys, s.cover, s.unstable_at)
    lam = s.top_eigenvalue
    mode = {}
    if with_mode:
        lam, mode = _mode_shape(model, vc * (1 + 1e-9))
    return CriticalSpeedResult(critical_speed=float(vc), hunting_frequency=abs(lam.imag) / (2 * math.pi),
                               eigenvalue=complex(lam.real, abs(lam.imag)), mode=mode,
                               unstable_at_all_speeds=False, stable_in_search_range=False,
                               certified_stable_to=float(s.cover), **base)


def _root_of_abscissa(system: LateralSystem, a: float, b: float, count: bool = False):
    """Brent's method for the crossing in ``[a, b]`` (stable at ``a``, unstable at ``b``).

    The root of the spectral abscissa itself when ``alpha(a) < 0``; of ``alpha - tol``
    when ``a`` is stable only within the rounding tolerance.  With ``count``, returns
    ``(root, eigenvalue problems solved)``.
    """
    calls = [0]

    def alpha(v):
        calls[0] += 1
        return system.abscissa(v)

    shift = alpha(a)[0] >= 0
    if shift:
        # ``a`` sits on the crossing within rounding: step down to a strictly stable
        # point so that the root found is alpha = 0 itself, as on every other path
        for k in range(10, 2, -1):
            a2 = a * (1 - 10.0 ** -k)
            if alpha(a2)[0] < 0:
                a, shift = a2, False
                break

    def f(v):
        x, t = alpha(v)
        return x - t if shift else x

    root = brentq(f, a, b, xtol=1e-12 * b, rtol=4 * np.finfo(float).eps, maxiter=200)
    return (root, calls[0]) if count else root


# =========================================================================== the fast search
#: Nodes per batch of the fast search, and their geometric ratio.
_FAST_FIRST_BATCH = 17
_FAST_BATCH = 8
_FAST_RATIO = 1.35
#: The fast search stops refining after this many nodes (then it certifies instead).
_FAST_MAX_NODES = 90


def _hermite_peak(ra, sa, rb, sb, h):
    """Largest value (and where) of the cubic Hermite interpolant on ``[0, h]``, elementwise."""
    d = (rb - ra) / h
    c2 = (3 * d - 2 * sa - sb) / h
    c3 = (sa + sb - 2 * d) / (h * h)
    best, where = np.maximum(ra, rb), np.where(ra >= rb, 0.0, h)
    qa, qb, qc = 3 * c3, 2 * c2, sa                 # p'(t) = qa t^2 + qb t + qc
    disc = qb * qb - 4 * qa * qc
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        lin = np.where(qb != 0, -qc / qb, np.nan)
        for t in ((-qb + sq) / (2 * qa), (-qb - sq) / (2 * qa)):
            t = np.where(np.abs(qa) > 1e-300, t, lin)
            ok = (disc >= 0) & (t > 0) & (t < h)
            val = ra + t * (sa + t * (c2 + t * c3))
            take = ok & (val > best)
            best, where = np.where(take, val, best), np.where(take, t, where)
    return best, where


class _Fast:
    """The default search: tracked eigenvalue branches with Hermite peak detection.

    Nodes carry every eigenvalue and its exact speed derivative.  Between two stable
    nodes each eigenvalue is paired with its continuation (midpoint predictions
    ``lambda + h/2 lambda'`` from both ends); the cubic Hermite interpolant of its
    real part bounds the branch.  An interval is refined where a branch's
    interpolated peak comes halfway to the axis from the better end, or where the
    two first-order predictions disagree by more than half the branch's distance
    to the axis; the first unstable node brackets the crossing, which is located
    by Brent's method and checked below by probes.
    """

    def __init__(self, system: LateralSystem, lo: float, hi: float):
        self.sys, self.lo, self.hi = system, lo, hi
        self.V = np.empty(0)
        self.lam = self.dlam = np.empty((0, system.n_states), complex)
        self.alpha = self.tol = np.empty(0)
        self.evaluations = 0
        self.checked: set = set()
        self.root_eigenvalue: complex | None = None
        self.root_vector = None

    def _add(self, speeds) -> None:
        speeds = np.setdiff1d(np.asarray(speeds, float), self.V)
        if not len(speeds):
            return
        lam, dlam, alpha, tol = eigen_derivatives(self.sys, speeds)
        self.evaluations += len(speeds)
        V = np.concatenate([self.V, speeds])
        order = np.argsort(V)
        self.V = V[order]
        self.lam, self.dlam = np.concatenate([self.lam, lam])[order], np.concatenate([self.dlam, dlam])[order]
        self.alpha, self.tol = np.concatenate([self.alpha, alpha])[order], np.concatenate([self.tol, tol])[order]

    def _suspicious(self, i: np.ndarray, crossing: bool = False) -> np.ndarray:
        """Refinement speeds for the intervals between nodes ``i`` and ``i + 1`` (``nan``: fine).

        With ``crossing`` the right node is unstable: its unstable branches are
        exempt from the peak and accuracy tests but must cross monotonically (a
        single root of their Hermite interpolant, rising), and every other branch
        is tested as usual -- so the bracket holds exactly one crossing.
        """
        j = i + 1
        h = (self.V[j] - self.V[i])[:, None]
        la, lb, da, db = self.lam[i], self.lam[j], self.dlam[i], self.dlam[j]
        pa = la + 0.5 * h * da
        pb = lb - 0.5 * h * db
        scale = np.abs(la)[:, :, None] + np.abs(lb)[:, None, :] + 1.0
        match = np.argmin(np.abs(pa[:, :, None] - pb[:, None, :]) / scale, axis=2)
        lb, db = np.take_along_axis(lb, match, 1), np.take_along_axis(db, match, 1)
        ra, rb = la.real, lb.real
        peak, where = _hermite_peak(ra, da.real, rb, db.real, h)
        top = np.maximum(ra, rb)
        margin = -top
        mean_margin = -0.5 * (ra + rb)
        miss = np.maximum(np.abs((lb - la - h * da).real), np.abs((la - lb + h * db).real))
        risky = (peak > -0.5 * margin) & (peak - top > 0.05 * np.abs(ra - rb))
        out = np.full(len(i), np.nan)
        if crossing:
            cross = rb > 0
            t = np.linspace(0.0, 1.0, 33)[:, None, None] * h
            d = (rb - ra) / h
            c2, c3 = (3 * d - 2 * da.real - db.real) / h, (da.real + db.real - 2 * d) / (h * h)
            p = ra + t * (da.real + t * (c2 + t * c3))
            monotone = np.all(np.diff(p, axis=0) > 0, axis=0) | ~cross
            if not np.all(monotone):
                return self.V[i] + 0.5 * h[:, 0]
            risky &= ~cross
            margin = np.where(cross, np.inf, margin)
            mean_margin = np.where(cross, np.inf, mean_margin)
        k = np.argmax(np.where(risky, peak, -np.inf), axis=1)
        rows = np.arange(len(i))
        t = np.clip(where[rows, k], 0.05 * h[:, 0], 0.95 * h[:, 0])
        inaccurate = np.any(miss > mean_margin, axis=1) & (h[:, 0] > 1e-3 * self.V[i])
        out = np.where(inaccurate, self.V[i] + 0.5 * h[:, 0], out)
        return np.where(risky.any(axis=1), self.V[i] + t, out)

    def run(self):
        """Return ``("unstable" | "stable" | "critical" | "fallback", V_cr, eigenvalue)``."""
        lo, hi = self.lo, self.hi
        nxt = lo
        while True:
            if self.evaluations > _FAST_MAX_NODES:
                return "fallback", None, None
            unstable = self.alpha > self.tol
            if len(self.V) and unstable[0]:
                return "unstable", None, None
            first_bad = int(np.argmax(unstable)) if unstable.any() else len(self.V)
            idx = np.array([i for i in range(min(first_bad, len(self.V)) - 1)
                            if (self.V[i], self.V[i + 1]) not in self.checked], dtype=int)
            refine = []
            if len(idx):
                v = self._suspicious(idx)
                ok = np.isnan(v)
                self.checked.update(zip(self.V[idx[ok]], self.V[idx[ok] + 1]))
                refine = list(v[~ok])
            if refine:
                self._add(refine)
                continue
            if first_bad < len(self.V):
                i = first_bad - 1
                v = self._suspicious(np.array([i]), crossing=True)[0]
                if np.isfinite(v):                 # something else might hide in the bracket: refine
                    self._add([v])
                    continue
                return "critical", self._locate(i, first_bad), self.root_eigenvalue
            if len(self.V) and self.V[-1] >= hi:
                return "stable", None, None
            start = self.V[-1] if len(self.V) else lo
            first = 0 if not len(self.V) else 1
            size = _FAST_FIRST_BATCH if not len(self.V) else _FAST_BATCH
            batch = [start * _FAST_RATIO**j for j in range(first, first + size)]
            batch = [v for v in batch if v < hi] + ([hi] if batch[-1] >= hi else [])
            self._add(batch)

    def _locate(self, i: int, j: int):
        """The crossing between the stable node ``i`` and the unstable node ``j``.

        The root of the Hermite interpolant of the crossing branch's real part is
        bracketed within ``1e-4`` relative, and Brent's method on the spectral
        abscissa finishes it (a handful of eigenvalue-only problems); the whole
        bracket is the fallback.  A node just below the root is then tracked like
        any other, so a second crossing hidden below the root would be found instead.
        """
        a, b = self.V[i], self.V[j]
        lam_b, dl_b = self.lam[j], self.dlam[j]
        kb = int(np.argmax(lam_b.real))
        pa = self.lam[i] + 0.5 * (b - a) * self.dlam[i]
        pb = lam_b[kb] - 0.5 * (b - a) * dl_b[kb]
        ka = int(np.argmin(np.abs(pa - pb)))
        ra, sa = self.lam[i][ka].real, self.dlam[i][ka].real
        rb, sb = lam_b[kb].real, dl_b[kb].real
        # root of the Hermite cubic (a few Newton steps from the secant root)
        h = b - a
        d = (rb - ra) / h
        c2, c3 = (3 * d - 2 * sa - sb) / h, (sa + sb - 2 * d) / (h * h)
        t = h * ra / (ra - rb)
        for _ in range(6):
            p, dp = ra + t * (sa + t * (c2 + t * c3)), sa + t * (2 * c2 + 3 * t * c3)
            if dp <= 0:
                break
            t = min(max(t - p / dp, 0.0), h)
        v = self._secant(a, b, a + t, sa + t * (2 * c2 + 3 * t * c3))
        lam, _, _, _, X = eigen_derivatives(self.sys, [v * (1 + 1e-9)], vectors=True)
        k = int(np.argmax(lam[0].real + 1e-12 * np.sign(lam[0].imag)))
        x = X[0, :self.sys.k, k]
        if lam[0, k].imag < 0:
            x = x.conj()
        self.root_eigenvalue, self.root_vector = complex(lam[0, k].real, abs(lam[0, k].imag)), x
        self.evaluations += 1
        return v

    def _secant(self, a: float, b: float, v: float, slope: float) -> float:
        """Root of the spectral abscissa in ``(a, b)`` from the guess ``v`` with slope ``slope``.

        Secant steps (the first with the Hermite slope), each kept inside the
        bracket, which is updated from the signs; Brent's method on the bracket
        if they stall.
        """
        def f(x):
            self.evaluations += 1
            return self.sys.abscissa(x)[0]

        fv = f(v)
        x0, f0 = None, None
        for _ in range(12):
            if fv < 0:
                a = max(a, v)
            else:
                b = min(b, v)
            if b - a <= 1e-12 * b or abs(fv) == 0:
                return v
            step = -fv / slope if x0 is None else -fv * (v - x0) / (fv - f0)
            x1 = v + step
            if not (a < x1 < b) or not math.isfinite(x1):
                break
            x0, f0, v = v, fv, x1
            fv = f(v)
            if abs(step) <= 1e-12 * v:
                return v
        return self._brent(a, b)

    def _unstable(self, v: float) -> bool:
        a, t = self.sys.abscissa(v)
        self.evaluations += 1
        return a > t

    def _brent(self, a: float, b: float) -> float:
        self.evaluations += 2
        return _root_of_abscissa(self.sys, a, b)


METHODS = ("fast", "certified", "exact")


def _fast_result(model: TruckModel, lo: float, hi: float, with_mode: bool) -> CriticalSpeedResult:
    system = LateralSystem.from_model(model)
    base = dict(model=model.kind, speed_range=(lo, hi), certified=False, method="fast")
    if system.fixed_abscissa > 1e3 * np.finfo(float).eps * system.fixed_scale:
        return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                                   unstable_at_all_speeds=True, stable_in_search_range=False, **base)
    search = _Fast(system, lo, hi)
    outcome, vc, lam = search.run()
    base["evaluations"] = search.evaluations
    if outcome == "fallback":
        r = _certified_results([model], lo, hi, with_mode, _GRID_POINTS)[0]
        r.evaluations += search.evaluations
        return r
    if outcome != "critical":
        return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                                   unstable_at_all_speeds=outcome == "unstable",
                                   stable_in_search_range=outcome == "stable", **base)
    mode = _mode_dict(model, system.keep, search.root_vector) if with_mode else {}
    return CriticalSpeedResult(critical_speed=vc, hunting_frequency=abs(lam.imag) / (2 * math.pi),
                               eigenvalue=complex(lam.real, abs(lam.imag)), mode=mode,
                               unstable_at_all_speeds=False, stable_in_search_range=False, **base)


def _certified_results(models, lo, hi, with_mode, grid_points, progress=None):
    out: list[CriticalSpeedResult] = []
    for start in range(0, len(models), _MODELS_PER_BATCH):
        chunk = models[start:start + _MODELS_PER_BATCH]
        searches = [_Search(LateralSystem.from_model(m), lo, hi, grid_points) for m in chunk]
        while any(s.outcome is None for s in searches):
            _run_round(searches)
        out += [_finish(s, m, with_mode) for s, m in zip(searches, chunk)]
        if progress:
            progress(len(out))
    return out


def critical_speeds(models, v_min: float | None = None, v_max: float | None = None, with_mode: bool = False,
                    method: str = "fast", grid_points: int = _GRID_POINTS, progress=None) -> list[CriticalSpeedResult]:
    """:func:`critical_speed` of many models (the certified method runs them in lock-step).

    Parameters
    ----------
    models : iterable of TruckModel
    v_min, v_max : float, optional
        Search range [m/s], default :data:`DEFAULT_SPEED_RANGE`.
    with_mode : bool
        Also compute the critical mode shapes (one extra eigenvector problem each).
    method : {"fast", "certified", "exact"}
        See :func:`critical_speed`.
    grid_points : int
        Nodes of the first speculative batch of each certified search.
    progress : callable, optional
        Called with the number of models finished (after each model or batch).

    Returns
    -------
    list of CriticalSpeedResult
        In the order of ``models``.
    """
    lo, hi = _check_range(v_min, v_max)
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    models = list(models)
    if method == "certified":
        return _certified_results(models, lo, hi, with_mode, grid_points, progress)
    out = []
    for m in models:
        out.append(_fast_result(m, lo, hi, with_mode) if method == "fast"
                   else critical_speed_exact(m, lo, hi, with_mode=with_mode))
        if progress:
            progress(len(out))
    return out


def critical_speed(model=None, kind: str = "10dof", v_min: float | None = None,
                   v_max: float | None = None, grid_points: int = _GRID_POINTS,
                   method: str = "fast") -> CriticalSpeedResult:
    """Lowest speed at which the truck loses stability (Lyapunov indirect method).

    Parameters
    ----------
    model : TruckModel or TruckParameters, optional
        A built model, or parameters (then ``kind`` selects the model).
        Defaults to the 10-DOF model with Appendix A data.
    kind : {"10dof", "6dof"}
    v_min, v_max : float, optional
        Search range [m/s], default :data:`DEFAULT_SPEED_RANGE`.
    grid_points : int
        Nodes of the first speculative batch of the certified search.
    method : {"fast", "certified", "exact"}
        ``"fast"`` (default): tracked eigenvalue branches with exact derivatives and
        Hermite peak detection; ``"certified"``: the interval proof of
        :mod:`truck_dynamics.certificate` (``result.certified``); ``"exact"``:
        :func:`critical_speed_exact`.  Costs and guarantees: ``docs/stability.md``.

    Returns
    -------
    CriticalSpeedResult

    Raises
    ------
    ValueError
        For a search range that is not ``0 < v_min < v_max`` (finite), or an unknown method.
    """
    m = _as_model(model, kind)
    return critical_speeds([m], v_min, v_max, with_mode=True, method=method, grid_points=grid_points)[0]


# =========================================================================== exact reference
def critical_speed_exact(model, v_min: float | None = None, v_max: float | None = None,
                         with_mode: bool = True) -> CriticalSpeedResult:
    """``V_cr`` from the complete set of Hopf candidates (independent of the certified search).

    Every speed where an eigenvalue can reach the imaginary axis is a real root of
    ``det(2 A(V) (.) I) = 0`` (:func:`truck_dynamics.certificate.hopf_candidates`).
    Between consecutive candidates the sign of the spectral abscissa is constant,
    so one eigenvalue computation per interval decides stability there; the first
    unstable interval starts at ``V_cr``, which is then refined by Brent's method.

    Parameters
    ----------
    model : TruckModel or TruckParameters
    v_min, v_max : float, optional
    with_mode : bool

    Returns
    -------
    CriticalSpeedResult
        ``method == "exact"``.
    """
    m = _as_model(model)
    lo, hi = _check_range(v_min, v_max)
    system = LateralSystem.from_model(m)
    base = dict(model=m.kind, speed_range=(lo, hi), method="exact")

    def unstable(V):
        a, t = system.abscissa(V)
        return a > t, a

    fixed_unstable = system.fixed_abscissa > 1e3 * np.finfo(float).eps * system.fixed_scale
    if fixed_unstable or unstable(lo)[0]:
        return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                                   unstable_at_all_speeds=True, stable_in_search_range=False,
                                   evaluations=1, **base)
    cands = hopf_candidates(system, lo, hi)
    edges = np.concatenate([[lo], cands[(cands > lo) & (cands < hi)], [hi]])
    evals, left = 2, lo
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        evals += 1
        if unstable(mid)[0]:
            # stable on (left, a), unstable on (a, b): the only sign change of alpha is near a
            vc = _root_of_abscissa(system, left, mid)
            if with_mode:
                lam, mode = _mode_shape(m, vc * (1 + 1e-9))
            else:
                w = np.linalg.eigvals(system.A(vc * (1 + 1e-9)))
                lam, mode = complex(w[np.argmax(w.real + 1e-12 * np.abs(w.imag))]), {}
            return CriticalSpeedResult(critical_speed=float(vc), hunting_frequency=abs(lam.imag) / (2 * math.pi),
                                       eigenvalue=complex(lam.real, abs(lam.imag)), mode=mode,
                                       unstable_at_all_speeds=False, stable_in_search_range=False,
                                       evaluations=evals, certified_stable_to=float(vc), **base)
        left = mid
    return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                               unstable_at_all_speeds=False, stable_in_search_range=True,
                               evaluations=evals, certified_stable_to=hi, **base)


# =========================================================================== root locus
@dataclass
class RootLocus:
    """Eigenvalues of ``A(V)`` against speed.

    Attributes
    ----------
    model : str
    speeds : ndarray (N,)
        [m/s]
    eigenvalues : ndarray (N, 2n) complex
        Sorted by descending real part at each speed (no mode tracking; see
        :func:`truck_dynamics.modes.track_modes` for continuous branches).
    """

    model: str
    speeds: np.ndarray
    eigenvalues: np.ndarray

    @property
    def spectral_abscissa(self) -> np.ndarray:
        return self.eigenvalues.real.max(axis=1)

    def to_rows(self):
        """Rows ``(speed_kmh, index, real, imag)`` for CSV output."""
        for v, ev in zip(self.speeds, self.eigenvalues):
            for k, lam in enumerate(ev):
                yield v / KMH, k, lam.real, lam.imag

    def plot(self, ax=None, critical: CriticalSpeedResult | None = None):
        """Root locus in the complex plane, coloured by speed [km/h]."""
        import matplotlib.pyplot as plt

        ax = ax or plt.figure(figsize=(7, 5)).gca()
        kmh = np.repeat(self.speeds / KMH, self.eigenvalues.shape[1])
        ev = self.eigenvalues.ravel()
        keep = ev.imag >= 0
        sc = ax.scatter(ev.real[keep], ev.imag[keep] / (2 * np.pi), c=kmh[keep], s=4, cmap="viridis")
        plt.colorbar(sc, ax=ax, label="speed V [km/h]")
        ax.axvline(0, color="k", lw=0.8)
        ax.axvspan(ax.get_xlim()[0], 0, color="tab:green", alpha=0.06, label="stable half-plane")
        if critical is not None and critical.eigenvalue is not None:
            ax.plot(critical.eigenvalue.real, critical.eigenvalue.imag / (2 * np.pi), "rx", ms=10,
                    label=f"V_cr = {critical.critical_speed_kmh:.1f} km/h")
        ax.set_xlabel("Re(lambda) [1/s]")
        ax.set_ylabel("Im(lambda) / 2 pi [Hz]")
        ax.set_title(f"Root locus, {self.model}")
        ax.legend(loc="best", fontsize=8)
        return ax


def root_locus(model=None, speeds=None, kind: str = "10dof") -> RootLocus:
    """Eigenvalues of ``A(V)`` over ``speeds`` [m/s] (default 5-600 km/h)."""
    m = _as_model(model, kind)
    speeds = np.linspace(5 * KMH, 600 * KMH, 240) if speeds is None else np.asarray(speeds, float)
    ev = eigenvalues(m, speeds)
    order = np.argsort(-ev.real, axis=1)
    return RootLocus(m.kind, speeds, np.take_along_axis(ev, order, axis=1))
