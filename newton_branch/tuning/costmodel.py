"""The cost model: predicted milliseconds of a complete single-frame IK solve per configuration.

Fitted by ``bench/fit_cost_model.py`` to the committed benchmark maps (``bench/results/<gpu>/ik.json``,
``bench/results/cpu-2core/ik-cost/ik.json``), shipped as ``cost_model.json``. Per device class (``"cuda"``,
``"cpu"``) and configuration, with ``r = log2(rows)`` (rows: problems x starts) and ``d = log2(dofs)``:

* ``LOG_QUADRATIC`` (CUDA): ``log(ms) = c0 + c1 r + c2 r^2 + c3 d + c4 r d``, linear least squares, the
  features clamped to the fitted range (a prediction never extrapolates a curve);
* ``OVERHEAD_ROWS`` (the CPU): ``ms = exp(c0 + c1 d) + rows exp(c2 + c3 d + c4 r)``, ``c4 >= 0``, fitted in
  ``log(ms)``: Warp's CPU backend runs a launch's threads one after another, so a solve costs its launches
  plus a time per row that grows with the rows' memory; rows follow that law, dofs outside the fitted range
  (beyond ``D_MARGIN``) have no prediction.

No prediction (``None``): the tuner times it after the predicted ones, ``auto`` never picks it untimed. No Warp.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

MODEL_FILE = Path(__file__).with_name("cost_model.json")
FORMAT = "newton-branch cost model"
VERSION = 2  # version 1: every fit LOG_QUADRATIC
N_COEFFICIENTS = 5
LOG_QUADRATIC, OVERHEAD_ROWS = "log-quadratic", "overhead+rows"
FORMULAS = {LOG_QUADRATIC: "log(ms) = c0 + c1 r + c2 r^2 + c3 d + c4 r d; r = log2(rows), d = log2(dofs); r, d clamped to the fitted range",
            OVERHEAD_ROWS: "ms = exp(c0 + c1 d) + rows exp(c2 + c3 d + c4 r); r = log2(rows), d = log2(dofs); d within the fitted range"}
FORM_OF_CLASS = {"cuda": LOG_QUADRATIC, "cpu": OVERHEAD_ROWS}
D_MARGIN = 0.25  # OVERHEAD_ROWS: dofs this far (in log2) outside the fitted range still predict (clamped), e.g. 41 for 35


def features(rows: int, dofs: int) -> tuple[float, float]:
    """``(r, d)``: log2 of the LM rows solved together and of the solved dofs."""
    return math.log2(max(int(rows), 1)), math.log2(max(int(dofs), 1))


def basis(r: float, d: float) -> list[float]:
    return [1.0, r, r * r, d, r * d]


@dataclass(frozen=True)
class Fit:
    """One configuration's fit on one device class.

    Attributes:
        coefficients: ``c0 .. c4`` of the formula of ``form`` (the module docstring).
        r_range, d_range: The ``(min, max)`` of the features the fit saw.
        n_rows: Measurements fitted; rms_log: root-mean-square residual of ``log(ms)``.
        form: ``LOG_QUADRATIC`` or ``OVERHEAD_ROWS``.
    """

    coefficients: tuple[float, ...]
    r_range: tuple[float, float]
    d_range: tuple[float, float]
    n_rows: int
    rms_log: float
    form: str = LOG_QUADRATIC

    def predict_ms(self, rows: int, dofs: int) -> float | None:
        """Predicted ms of one solve of ``rows`` LM rows over ``dofs`` dofs (``None``: dofs outside an
        ``OVERHEAD_ROWS`` fit's range)."""
        r, d = features(rows, dofs)
        c = self.coefficients
        if self.form == OVERHEAD_ROWS:
            if not self.d_range[0] - D_MARGIN <= d <= self.d_range[1] + D_MARGIN:
                return None
            d = min(max(d, self.d_range[0]), self.d_range[1])
            return math.exp(c[0] + c[1] * d) + max(int(rows), 1) * math.exp(c[2] + c[3] * d + c[4] * r)
        r = min(max(r, self.r_range[0]), self.r_range[1])
        d = min(max(d, self.d_range[0]), self.d_range[1])
        return math.exp(sum(ci * b for ci, b in zip(c, basis(r, d))))

    def as_dict(self) -> dict:
        return {"form": self.form, "coefficients": list(self.coefficients), "r_range": list(self.r_range), "d_range": list(self.d_range),
                "n_rows": self.n_rows, "rms_log": self.rms_log}


def fit(samples: list[tuple[int, int, float]], ridge: float = 1e-3, form: str = LOG_QUADRATIC) -> Fit:
    """The fit of ``form`` to ``samples`` of ``(rows, dofs, ms)``, least squares in ``log(ms)``, ridge-damped
    so that a fit over one robot or one batch stays finite. Needs at least two samples."""
    import numpy as np

    if len(samples) < 2:
        raise ValueError(f"cost model fit: {len(samples)} measurement(s); at least 2 are needed")
    if form not in FORMULAS:
        raise ValueError(f"cost model fit: form {form!r}; choose {' or '.join(FORMULAS)}")
    F = np.array([features(rw, dof) for rw, dof, _ in samples])
    y = np.log(np.array([ms for _, _, ms in samples], np.float64))
    if form == OVERHEAD_ROWS:
        rows = np.array([max(int(rw), 1) for rw, _, _ in samples], np.float64)
        c = _fit_overhead_rows(F[:, 0], F[:, 1], rows, y, ridge)
        residual = np.log(np.exp(c[0] + c[1] * F[:, 1]) + rows * np.exp(c[2] + c[3] * F[:, 1] + c[4] * F[:, 0])) - y
    else:
        A = np.array([basis(r, d) for r, d in F])
        c = np.linalg.solve(A.T @ A + ridge * np.eye(N_COEFFICIENTS), A.T @ y)
        residual = A @ c - y
    rms = float(np.sqrt(np.mean(residual**2)))
    return Fit(tuple(float(v) for v in c), (float(F[:, 0].min()), float(F[:, 0].max())), (float(F[:, 1].min()), float(F[:, 1].max())),
               len(samples), rms, form)


def _fit_overhead_rows(r, d, rows, y, ridge: float):
    """``OVERHEAD_ROWS``'s coefficients: Levenberg-Marquardt on ``log(ms)`` from the fixed part at the
    fewest rows and a per-row time of the rest, ``c4`` held at 0 where it would go negative."""
    import numpy as np

    def model(c):
        a, b = np.exp(c[0] + c[1] * d), rows * np.exp(c[2] + c[3] * d + c[4] * r)
        return a, b, np.log(a + b)

    def solve(c, free):
        damping = 1e-2
        for _ in range(500):
            a, b, m = model(c)
            res = m - y
            J = np.stack([a, a * d, b, b * d, b * r], axis=1) / (a + b)[:, None]
            J = J[:, free]
            H = J.T @ J + ridge * np.eye(len(free))
            step = np.linalg.solve(H + damping * np.diag(np.diag(H)), -J.T @ res)
            trial = c.copy()
            trial[free] += step
            if np.sum((model(trial)[2] - y) ** 2) < np.sum(res**2):
                c, damping = trial, damping / 3
                if np.abs(step).max() < 1e-10:
                    break
            else:
                damping *= 4
        return c

    ms = np.exp(y)
    start = np.array([np.log(0.5 * ms.min()), 0.0, np.log(np.median(0.5 * ms / rows)), 0.0, 0.0])
    c = solve(start, [0, 1, 2, 3, 4])
    if c[4] < 0:  # a time per row that falls with the rows: hold it constant instead
        start[4] = 0.0
        c = solve(start, [0, 1, 2, 3])
    return c


class CostModel:
    """Fits by device class and configuration name (see the module docstring).

    Attributes:
        fits: ``{device_class: {configuration name: Fit}}``.
        sources: The benchmark files the fits were made from.
    """

    def __init__(self, fits: dict[str, dict[str, Fit]], sources: tuple[str, ...] = ()):
        self.fits = fits
        self.sources = tuple(sources)

    @staticmethod
    def device_class(cuda: bool) -> str:
        return "cuda" if cuda else "cpu"

    def predict_ms(self, config: str, rows: int, dofs: int, *, cuda: bool) -> float | None:
        """Predicted ms of one complete solve under ``config`` (a configuration name), or ``None``
        where the model has no measurements of it on this device class."""
        f = self.fits.get(self.device_class(cuda), {}).get(config)
        return None if f is None else f.predict_ms(rows, dofs)

    def rank(self, configs, rows: int, dofs: int, *, cuda: bool) -> list[tuple[object, float | None]]:
        """``configs`` (objects whose ``str()`` is the configuration name) with their predictions, the
        predicted fastest first, those without a prediction last in their given order."""
        pred = [(c, self.predict_ms(str(c), rows, dofs, cuda=cuda)) for c in configs]
        known = sorted((p for p in pred if p[1] is not None), key=lambda p: p[1])
        return known + [p for p in pred if p[1] is None]

    def as_dict(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "formulas": FORMULAS, "sources": list(self.sources),
                "fits": {dc: {name: f.as_dict() for name, f in sorted(fs.items())} for dc, fs in sorted(self.fits.items())}}

    @classmethod
    def from_dict(cls, data: dict) -> CostModel:
        """A model from its ``as_dict`` form (version 2, or version 1: every fit ``LOG_QUADRATIC``).

        Raises:
            ValueError: For another format or version, an unknown form, or a fit without 5 finite coefficients.
        """
        if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("version") not in (1, VERSION):
            raise ValueError(f"not a {FORMAT} (version 1 or {VERSION})")
        fits = {dc: {name: Fit(tuple(f["coefficients"]), tuple(f["r_range"]), tuple(f["d_range"]), int(f["n_rows"]), float(f["rms_log"]),
                               f.get("form", LOG_QUADRATIC))
                     for name, f in fs.items()} for dc, fs in data["fits"].items()}
        for dc, fs in fits.items():
            for name, f in fs.items():
                if f.form not in FORMULAS:
                    raise ValueError(f"cost model: the fit of {name!r} on {dc} has form {f.form!r}; known: {', '.join(FORMULAS)}")
                if len(f.coefficients) != N_COEFFICIENTS or not all(math.isfinite(c) for c in f.coefficients):
                    raise ValueError(f"cost model: the fit of {name!r} on {dc} has {len(f.coefficients)} coefficients or a non-finite one")
        return cls(fits, tuple(data.get("sources", ())))


_SHIPPED: CostModel | None = None


def shipped() -> CostModel:
    """The model shipped with the package (``cost_model.json``; empty where the file is absent)."""
    global _SHIPPED
    if _SHIPPED is None:
        _SHIPPED = CostModel.from_dict(json.loads(MODEL_FILE.read_text())) if MODEL_FILE.is_file() else CostModel({})
    return _SHIPPED
