"""Critical hunting speed by Lyapunov's indirect method (Lee & Cheng, Sec. 3).

The truck is asymptotically stable at speed ``V`` when every eigenvalue of
``A(V)`` (eq 25) has a negative real part.  The critical hunting speed is the
*lowest* speed ``V > 0`` at which an eigenvalue gets a positive real part
(the paper's sentence in Sec. 3 states it the other way round).

A real eigenvalue cannot cross zero as ``V`` varies: ``det A(V) = det(M^-1 K)``
and ``K`` does not depend on ``V``.  Every loss of stability is therefore a
Hopf crossing, a pair ``+-i omega`` with ``omega > 0``, whose frequency is the
hunting frequency ``omega / 2 pi``.

Search (see ``docs/stability.md``): the spectral abscissa ``alpha(V)`` is
evaluated on a geometric grid in one batched eigenvalue call; every local
maximum of the sampled ``alpha`` is refined by a bounded maximisation so that
an unstable window narrower than the grid spacing is not skipped; the first
bracket ``alpha <= 0 < alpha`` is then solved by Brent's method.  ``alpha``
tends to ``0-`` like ``-V/10`` as ``V -> 0`` (the ``1/V`` creep damping), so
positivity is judged against a tolerance scaled with ``||A(V)||``, never
against zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from .model import TruckModel, build_model
from .parameters import TruckParameters

__all__ = [
    "DEFAULT_SPEED_RANGE",
    "KMH",
    "spectral_abscissa",
    "eigenvalues",
    "critical_speed",
    "CriticalSpeedResult",
    "root_locus",
    "RootLocus",
]

#: 1 km/h in m/s.
KMH = 1.0 / 3.6
#: Default search range [m/s]: 1 m/s (3.6 km/h) to 1500 km/h.
DEFAULT_SPEED_RANGE = (1.0, 1500.0 * KMH)
_GRID_POINTS = 40
_EPS = np.finfo(float).eps


def _as_model(model, kind="10dof") -> TruckModel:
    if isinstance(model, TruckModel):
        return model
    if model is None or isinstance(model, TruckParameters):
        return build_model(model, kind)
    raise TypeError(f"expected a TruckModel or TruckParameters, got {type(model).__name__}")


def _tolerance(A) -> np.ndarray:
    """Real parts below this count as zero (rounding of the eigen-solver)."""
    return 1e3 * _EPS * np.abs(A).sum(axis=-2).max(axis=-1)


def eigenvalues(model: TruckModel, speeds) -> np.ndarray:
    """Eigenvalues of ``A(V)`` for each speed, shape ``(len(speeds), 2n)``."""
    return np.linalg.eigvals(model.A_batch(np.atleast_1d(speeds)))


def _margin(model: TruckModel, speeds) -> np.ndarray:
    """``alpha(V) - tol(V)``: positive exactly where the truck is unstable."""
    A = model.A_batch(np.atleast_1d(speeds))
    return np.linalg.eigvals(A).real.max(axis=-1) - _tolerance(A)


def spectral_abscissa(model: TruckModel, V: float) -> float:
    """Largest real part of the eigenvalues of ``A(V)`` [1/s]."""
    return float(np.linalg.eigvals(model.A(V)).real.max())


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
        phases relative to that largest component.
    unstable_at_all_speeds : bool
        Unstable already at the lowest speed searched.
    stable_in_search_range : bool
        No eigenvalue with a positive real part anywhere in the range.
    speed_range : tuple
        ``(v_min, v_max)`` searched [m/s].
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

    @property
    def critical_speed_kmh(self) -> float | None:
        return None if self.critical_speed is None else self.critical_speed / KMH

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


def _mode_shape(model: TruckModel, V: float):
    """Crossing eigenvalue and mode shape just above ``V``."""
    w, X = np.linalg.eig(model.A(V))
    k = int(np.argmax(w.real + 1e-12 * np.abs(w.imag)))   # of a pair, the one with Im > 0
    lam, v = complex(w[k]), X[: model.n_dof, k]
    if lam.imag < 0:
        lam, v = lam.conjugate(), v.conjugate()
    ref = int(np.argmax(np.abs(v)))
    v = v / v[ref]
    mode = {name: (float(abs(c)), float(np.degrees(np.angle(c)))) for name, c in zip(model.coordinates, v)}
    return lam, mode


def critical_speed(model=None, kind: str = "10dof", v_min: float | None = None,
                   v_max: float | None = None, grid_points: int = _GRID_POINTS) -> CriticalSpeedResult:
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
        Points of the initial geometric grid.

    Returns
    -------
    CriticalSpeedResult

    Raises
    ------
    ValueError
        For a search range that is not ``0 < v_min < v_max`` (finite).
    """
    m = _as_model(model, kind)
    lo = DEFAULT_SPEED_RANGE[0] if v_min is None else float(v_min)
    hi = DEFAULT_SPEED_RANGE[1] if v_max is None else float(v_max)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"speed search range must satisfy 0 < v_min < v_max, got [{lo!r}, {hi!r}] m/s")
    V = np.geomspace(lo, hi, max(int(grid_points), 3))
    g = _margin(m, V)
    evals = len(V)
    base = dict(model=m.kind, speed_range=(lo, hi))
    if g[0] > 0:
        return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                                   unstable_at_all_speeds=True, stable_in_search_range=False,
                                   evaluations=evals, **base)

    def f(v):
        nonlocal evals
        evals += 1
        return float(_margin(m, v)[0])

    # First grid point that is unstable, after looking inside every sampled peak
    # (an unstable window narrower than the grid spacing shows as a local maximum).
    bracket = None
    for j in range(1, len(V)):
        if g[j] > 0:
            bracket = (V[j - 1], V[j])
            break
        if j + 1 < len(V) and g[j] >= g[j - 1] and g[j] >= g[j + 1]:
            res = minimize_scalar(lambda v: -f(v), bounds=(V[j - 1], V[j + 1]), method="bounded",
                                  options={"xatol": 1e-6 * V[j]})
            if -res.fun > 0:
                bracket = (V[j - 1], float(res.x))
                break
    if bracket is None:
        return CriticalSpeedResult(critical_speed=None, hunting_frequency=None, eigenvalue=None, mode={},
                                   unstable_at_all_speeds=False, stable_in_search_range=True,
                                   evaluations=evals, **base)
    a, b = bracket

    def alpha(v):
        nonlocal evals
        evals += 1
        return spectral_abscissa(m, v)

    while True:
        # The tolerance decides which grid points are unstable; the crossing
        # itself is the root of alpha, wherever alpha(a) <= 0 < alpha(b) allows.
        root_of = alpha if alpha(a) <= 0 < alpha(b) else f
        vc = brentq(root_of, a, b, xtol=1e-12 * b, rtol=4 * _EPS, maxiter=200)
        # Brent finds *a* root of the bracket; make sure none lies below it.
        probe = np.linspace(a, vc, 10)[1:-1]
        gp = _margin(m, probe)
        evals += len(probe)
        if not np.any(gp > 0):
            break
        b = probe[int(np.argmax(gp > 0))]
    lam, mode = _mode_shape(m, vc * (1 + 1e-9))
    return CriticalSpeedResult(critical_speed=float(vc), hunting_frequency=abs(lam.imag) / (2 * math.pi),
                               eigenvalue=lam, mode=mode, unstable_at_all_speeds=False,
                               stable_in_search_range=False, evaluations=evals, **base)


@dataclass
class RootLocus:
    """Eigenvalues of ``A(V)`` against speed.

    Attributes
    ----------
    model : str
    speeds : ndarray (N,)
        [m/s]
    eigenvalues : ndarray (N, 2n) complex
        Sorted by descending real part at each speed (no mode tracking).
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
