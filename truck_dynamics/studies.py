"""Parameter studies of the critical hunting speed (Lee & Cheng Figs 6-11) and the study engine.

:func:`sweep` varies one parameter of :mod:`truck_dynamics.parameters` over a set
of values (linear or log spacing) for one or both models and one or several
conicities, and records ``V_cr`` at each point.

:func:`run_study` is the engine behind the stability maps and the uncertainty
studies: ``V_cr`` for every row of a table of parameter values, in chunks of
thousands of rows (one task each), with the results appended to a CSV file as
each chunk finishes.  Started again on the same file, a study skips the rows
already there, so an interrupted study resumes where it stopped and ends with
exactly the result of an uninterrupted one.  Chunks run in-process by default
(:class:`InProcessExecutor`) or on Dask through
:func:`truck_dynamics.distributed.dask_executor`: the same code path, only the
``executor`` differs.  numpy only (Dask is imported by :mod:`.distributed`).
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from .model import build_model
from .parameters import ParameterError, TruckParameters, spec
from .stability import KMH, critical_speeds

__all__ = ["SweepCurve", "SweepResult", "sweep", "sweep_values", "StudySpec", "StudyResult", "run_study",
           "evaluate_rows", "InProcessExecutor", "STATUS", "DEFAULT_CHUNK"]


def write_rows_csv(path, rows) -> None:
    """Write an iterable of dicts (one result row each) as a CSV with a header."""
    rows = list(rows)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def sweep_values(start: float, stop: float, points: int, log: bool = False) -> np.ndarray:
    """``points`` values from ``start`` to ``stop`` (geometric if ``log``)."""
    if points < 2:
        raise ValueError(f"a sweep needs at least 2 points, got {points}")
    if log:
        if start <= 0 or stop <= 0:
            raise ValueError("a log sweep needs positive end points")
        return np.geomspace(start, stop, points)
    return np.linspace(start, stop, points)


@dataclass
class SweepCurve:
    """``V_cr`` against one parameter for one model and conicity.

    Attributes
    ----------
    model : str
    conicity : float
    critical_speed : ndarray
        [m/s]; ``nan`` where there is no crossing in the search range.
    hunting_frequency : ndarray
        [Hz]; ``nan`` likewise.
    status : list of str
        ``"critical"``, ``"stable"`` (in the whole range) or ``"unstable"``
        (at all speeds) per point.
    """

    model: str
    conicity: float
    critical_speed: np.ndarray
    hunting_frequency: np.ndarray
    status: list

    @property
    def label(self) -> str:
        return f"{self.model}, lambda={self.conicity:g}"


@dataclass
class SweepResult:
    """Outcome of :func:`sweep`: one curve per (model, conicity)."""

    parameter: str
    unit: str
    values: np.ndarray
    curves: list = field(default_factory=list)

    def to_rows(self):
        for c in self.curves:
            for x, v, f, s in zip(self.values, c.critical_speed, c.hunting_frequency, c.status):
                yield {"parameter": self.parameter, "value": x, "model": c.model, "conicity": c.conicity,
                       "critical_speed_m_s": v, "critical_speed_kmh": v / KMH, "hunting_frequency_hz": f,
                       "status": s}

    def to_csv(self, path) -> None:
        write_rows_csv(path, self.to_rows())

    def to_dict(self) -> dict:
        def clean(a):
            return [None if not math.isfinite(v) else float(v) for v in a]

        return {"parameter": self.parameter, "unit": self.unit, "values": self.values.tolist(),
                "curves": [{"model": c.model, "conicity": c.conicity,
                            "critical_speed_m_s": clean(c.critical_speed),
                            "critical_speed_kmh": clean(c.critical_speed / KMH),
                            "hunting_frequency_hz": clean(c.hunting_frequency), "status": c.status}
                           for c in self.curves]}

    def plot(self, ax=None, log: bool | None = None, title: str | None = None):
        """``V_cr`` [km/h] against the parameter, one line per curve."""
        import matplotlib.pyplot as plt

        ax = ax or plt.figure(figsize=(6.5, 4.2)).gca()
        styles = {"10dof": "-", "6dof": "--"}
        for c in self.curves:
            ax.plot(self.values, c.critical_speed / KMH, styles.get(c.model, "-"), marker=".", ms=3,
                    label=c.label)
        if log if log is not None else (self.values.min() > 0 and self.values.max() / self.values.min() > 50):
            ax.set_xscale("log")
        ax.set_xlabel(f"{self.parameter} [{self.unit}]")
        ax.set_ylabel("critical hunting speed V_cr [km/h]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        if title:
            ax.set_title(title, fontsize=9)
        return ax


def sweep(parameter: str, values, models=("10dof",), conicities=None, params: TruckParameters | None = None,
          v_min: float | None = None, v_max: float | None = None, progress=None,
          method: str = "fast") -> SweepResult:
    """``V_cr`` over ``values`` of one parameter.

    Parameters
    ----------
    parameter : str
        A name of :data:`truck_dynamics.parameters.PARAMETER_TABLE`.
    values : array_like
        Values to try (each validated).
    models : sequence of {"10dof", "6dof"}
    conicities : sequence of float, optional
        Default: the conicity of ``params``.
    params : TruckParameters, optional
        Base parameters (Appendix A by default).
    v_min, v_max : float, optional
        Search range [m/s].
    progress : callable, optional
        Called with the number of points finished after each point.
    method : {"fast", "certified", "exact"}
        See :func:`truck_dynamics.stability.critical_speed`.

    Returns
    -------
    SweepResult
    """
    s = spec(parameter)
    values = np.asarray(values, dtype=float)
    for v in values:
        s.check(v)
    base = params or TruckParameters()
    conicities = [base.conicity] if conicities is None else [float(c) for c in conicities]
    result = SweepResult(parameter, s.unit, values)
    done = 0
    for kind in models:
        for lam in conicities:
            vcr = np.full(len(values), np.nan)
            freq = np.full(len(values), np.nan)
            status = []
            p_lam = base.with_updates(conicity=lam)
            models = [build_model(p_lam.with_updates({parameter: x}), kind) for x in values]
            offset = done
            results = critical_speeds(models, v_min=v_min, v_max=v_max, method=method,
                                      progress=(lambda k: progress(offset + k)) if progress else None)
            for k, r in enumerate(results):
                if r.critical_speed is not None:
                    vcr[k], freq[k] = r.critical_speed, r.hunting_frequency
                status.append(r.status)
            done += len(values)
            result.curves.append(SweepCurve(kind, lam, vcr, freq, status))
    return result


# =========================================================================== the study engine
#: Status codes stored per row.
STATUS = {0: "critical", 1: "stable", 2: "unstable", 3: "invalid"}
_CODE = {v: k for k, v in STATUS.items()}
#: Rows per task (each task does this many V_cr evaluations).
DEFAULT_CHUNK = 2000
_FIELDS = ("critical_speed_m_s", "critical_speed_kmh", "hunting_frequency_hz", "status")


@dataclass(frozen=True)
class StudySpec:
    """What a study evaluates for each row of parameter values.

    Attributes
    ----------
    names : tuple of str
        Parameters varied (columns of the rows).
    base : tuple of (str, float)
        All other parameters.
    kind : {"10dof", "6dof"}
    v_min, v_max : float or None
        Search range [m/s].
    method : {"fast", "certified", "exact"}
    """

    names: tuple
    base: tuple
    kind: str = "10dof"
    v_min: float | None = None
    v_max: float | None = None
    method: str = "fast"

    @classmethod
    def make(cls, names, params: TruckParameters | None = None, kind="10dof", v_min=None, v_max=None,
             method="fast") -> "StudySpec":
        """Validated spec: known parameter names, no duplicates."""
        names = tuple(names)
        for n in names:
            spec(n)
        if len(set(names)) != len(names):
            raise ValueError(f"a parameter is listed twice: {names}")
        return cls(names, tuple((params or TruckParameters()).to_dict().items()), kind, v_min, v_max, method)

    def fingerprint(self, rows: np.ndarray) -> str:
        """Hash of the spec and the rows (a resumed study must be the same study)."""
        h = hashlib.sha256(json.dumps([self.names, self.base, self.kind, self.v_min, self.v_max, self.method],
                                      sort_keys=True).encode())
        h.update(np.ascontiguousarray(rows, dtype=float).tobytes())
        return h.hexdigest()


def evaluate_rows(spec_: StudySpec, rows) -> np.ndarray:
    """``V_cr`` [m/s], frequency [Hz] and status code for each row: shape ``(len(rows), 3)``.

    Rows with values outside a parameter's range get status ``invalid`` (NaN results).
    Module-level and picklable: this is the task a Dask worker runs.
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    base = TruckParameters.from_mapping(dict(spec_.base))
    out = np.full((len(rows), 3), np.nan)
    models, where = [], []
    for k, row in enumerate(rows):
        try:
            models.append(build_model(base.with_updates(dict(zip(spec_.names, row))), spec_.kind))
            where.append(k)
        except ParameterError:
            out[k, 2] = _CODE["invalid"]
    for k, r in zip(where, critical_speeds(models, spec_.v_min, spec_.v_max, method=spec_.method)):
        out[k] = (np.nan if r.critical_speed is None else r.critical_speed,
                  np.nan if r.hunting_frequency is None else r.hunting_frequency, _CODE[r.status])
    return out


class InProcessExecutor:
    """Runs the chunks one after the other in this process (the default)."""

    workers = 1

    def map_unordered(self, fn: Callable, tasks: Iterable[tuple]) -> Iterator[tuple[int, object]]:
        """Yield ``(task_index, fn(*task))`` as tasks finish."""
        for i, args in enumerate(tasks):
            yield i, fn(*args)


@dataclass
class StudyResult:
    """``V_cr`` for every row of a study.

    Attributes
    ----------
    names : tuple of str
    values : ndarray (N, d)
    critical_speed, hunting_frequency : ndarray (N,)
        [m/s], [Hz]; NaN without a crossing.
    status : ndarray (N,) of int
        Codes of :data:`STATUS`.
    resumed : int
        Rows read back from an existing output file.
    """

    names: tuple
    values: np.ndarray
    critical_speed: np.ndarray
    hunting_frequency: np.ndarray
    status: np.ndarray
    resumed: int = 0

    def status_names(self) -> list:
        return [STATUS[int(c)] for c in self.status]


def _read_existing(path: Path, fingerprint: str, names: tuple, n_rows: int):
    """Rows already in ``path`` (``index -> (vcr, freq, status)``); refuse another study's file."""
    meta = path.with_name(path.name + ".meta.json")
    if not meta.exists():
        raise ValueError(f"{path} exists but has no {meta.name}; not a study file (remove it or pick another)")
    info = json.loads(meta.read_text())
    if info.get("fingerprint") != fingerprint:
        raise ValueError(f"{path} belongs to a different study (other parameters, rows or settings)")
    done = {}
    with open(path, newline="", encoding="utf-8") as fh:
        lines = fh.read().split("\n")
    header = lines[0].split(",") if lines else []
    if header != ["index", *names, *_FIELDS]:
        raise ValueError(f"{path}: unexpected header {header}")
    width = len(header)
    for line in lines[1:]:
        cells = line.split(",")
        if len(cells) != width:
            continue                                   # a line cut short by an interruption
        try:
            k = int(cells[0])
            vcr, freq, status = float(cells[-4]), float(cells[-2]), _CODE[cells[-1]]
        except (ValueError, KeyError):
            continue
        if 0 <= k < n_rows:
            done[k] = (vcr, freq, status)
    return done


def _rewrite(path: Path, header, done: dict, rows: np.ndarray) -> None:
    """Rewrite the file from the complete lines read back (drops a cut-short last line)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        fh.write(",".join(header) + "\n")
        for k in sorted(done):
            fh.write(_line(k, rows[k], *done[k]))
    os.replace(tmp, path)


def _line(k: int, row, vcr: float, freq: float, status: float) -> str:
    cells = [str(k)] + [repr(float(x)) for x in row] + [repr(float(vcr)), repr(float(vcr) / KMH),
                                                       repr(float(freq)), STATUS[int(status)]]
    return ",".join(cells) + "\n"


def run_study(spec_: StudySpec, rows, out=None, chunk_size: int = DEFAULT_CHUNK, executor=None,
              progress: Callable | None = None, max_chunks: int | None = None) -> StudyResult:
    """``V_cr`` for every row, chunked, written incrementally, resumable.

    Parameters
    ----------
    spec_ : StudySpec
    rows : array_like (N, d)
        Parameter values, columns in the order of ``spec_.names``.
    out : path, optional
        CSV file written as chunks finish (plus ``<out>.meta.json``).  If it exists
        and belongs to the same study, the rows in it are not computed again.
    chunk_size : int
        Rows per task.
    executor : optional
        Anything with ``map_unordered(fn, tasks)`` (:class:`InProcessExecutor` by
        default; :func:`truck_dynamics.distributed.dask_executor` for Dask).
    progress : callable, optional
        ``progress(done, total)`` after each chunk.
    max_chunks : int, optional
        Stop after this many chunks (to test resuming); the result then holds NaN
        and status ``invalid`` for the rows not done.

    Returns
    -------
    StudyResult
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    if rows.shape[1] != len(spec_.names):
        raise ValueError(f"rows have {rows.shape[1]} columns for {len(spec_.names)} parameters")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    n = len(rows)
    res = np.full((n, 3), np.nan)
    res[:, 2] = _CODE["invalid"]
    have = np.zeros(n, dtype=bool)
    header = ["index", *spec_.names, *_FIELDS]
    fh = None
    resumed = 0
    if out is not None:
        path = Path(out)
        fp = spec_.fingerprint(rows)
        if path.exists():
            done = _read_existing(path, fp, spec_.names, n)
            _rewrite(path, header, done, rows)
            for k, v in done.items():
                res[k], have[k] = v, True
            resumed = len(done)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.with_name(path.name + ".meta.json").write_text(json.dumps(
                {"fingerprint": fp, "names": spec_.names, "rows": n, "kind": spec_.kind, "method": spec_.method,
                 "v_min": spec_.v_min, "v_max": spec_.v_max}, indent=1))
            path.write_text(",".join(header) + "\n")
        fh = open(path, "a", newline="", encoding="utf-8")
    todo = np.flatnonzero(~have)
    chunks = [todo[i:i + chunk_size] for i in range(0, len(todo), chunk_size)]
    if max_chunks is not None:
        chunks = chunks[:max_chunks]
    finished = int(have.sum())
    if progress:
        progress(finished, n)
    executor = executor or InProcessExecutor()
    try:
        for i, chunk_res in executor.map_unordered(evaluate_rows, [(spec_, rows[c]) for c in chunks]):
            idx = chunks[i]
            res[idx] = chunk_res
            if fh is not None:
                fh.write("".join(_line(k, rows[k], *chunk_res[j]) for j, k in enumerate(idx)))
                fh.flush()
                os.fsync(fh.fileno())
            finished += len(idx)
            if progress:
                progress(finished, n)
    finally:
        if fh is not None:
            fh.close()
    return StudyResult(spec_.names, rows, res[:, 0], res[:, 1], res[:, 2].astype(int), resumed)
