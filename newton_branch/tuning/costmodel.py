"""The cost model: predicted milliseconds of a complete single-frame IK solve per configuration.

Fitted by ``bench/fit_cost_model.py`` to the committed benchmark maps (``bench/results/<gpu>/ik*.json``
on CUDA, ``bench/results/cpu-2core/ik*.json`` on the CPU) and shipped as ``cost_model.json`` beside this
module. Per device class (``"cuda"``, ``"cpu"``) and configuration name, a least-squares fit

    log(ms) = c0 + c1 r + c2 r^2 + c3 d + c4 r d,   r = log2(rows), d = log2(dofs)

where ``rows`` are the LM rows solved together (problems x starts) and ``dofs`` the solved dofs; the
features are clamped to the range each fit saw, so a prediction never extrapolates a curve. A
configuration without measurements has no prediction (``None``): the tuner times it after the predicted
ones, and ``auto`` never picks it untimed. Pure Python, no Warp.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

MODEL_FILE = Path(__file__).with_name("cost_model.json")
FORMAT = "newton-branch cost model"
N_COEFFICIENTS = 5


def features(rows: int, dofs: int) -> tuple[float, float]:
    """``(r, d)``: log2 of the LM rows solved together and of the solved dofs."""
    return math.log2(max(int(rows), 1)), math.log2(max(int(dofs), 1))


def basis(r: float, d: float) -> list[float]:
    return [1.0, r, r * r, d, r * d]


@dataclass(frozen=True)
class Fit:
    """One configuration's fit on one device class.

    Attributes:
        coefficients: ``c0 .. c4`` of the module docstring's formula.
        r_range, d_range: The ``(min, max)`` of the features the fit saw.
        n_rows: Measurements fitted; rms_log: root-mean-square residual of ``log(ms)``.
    """

    coefficients: tuple[float, ...]
    r_range: tuple[float, float]
    d_range: tuple[float, float]
    n_rows: int
    rms_log: float

    def predict_ms(self, rows: int, dofs: int) -> float:
        r, d = features(rows, dofs)
        r = min(max(r, self.r_range[0]), self.r_range[1])
        d = min(max(d, self.d_range[0]), self.d_range[1])
        return math.exp(sum(c * b for c, b in zip(self.coefficients, basis(r, d))))

    def as_dict(self) -> dict:
        return {"coefficients": list(self.coefficients), "r_range": list(self.r_range), "d_range": list(self.d_range),
                "n_rows": self.n_rows, "rms_log": self.rms_log}


def fit(samples: list[tuple[int, int, float]], ridge: float = 1e-3) -> Fit:
    """Least squares of ``log(ms)`` on the basis for ``samples`` of ``(rows, dofs, ms)`` (ridge-damped,
    so a fit over one robot or one batch stays finite). Needs at least two samples."""
    import numpy as np

    if len(samples) < 2:
        raise ValueError(f"cost model fit: {len(samples)} measurement(s); at least 2 are needed")
    F = np.array([features(rw, dof) for rw, dof, _ in samples])
    A = np.array([basis(r, d) for r, d in F])
    y = np.log(np.array([ms for _, _, ms in samples], np.float64))
    c = np.linalg.solve(A.T @ A + ridge * np.eye(N_COEFFICIENTS), A.T @ y)
    rms = float(np.sqrt(np.mean((A @ c - y) ** 2)))
    return Fit(tuple(float(v) for v in c), (float(F[:, 0].min()), float(F[:, 0].max())), (float(F[:, 1].min()), float(F[:, 1].max())),
               len(samples), rms)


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
        return {"format": FORMAT, "version": 1, "formula": "log(ms) = c0 + c1 r + c2 r^2 + c3 d + c4 r d; r = log2(rows), d = log2(dofs)",
                "sources": list(self.sources),
                "fits": {dc: {name: f.as_dict() for name, f in sorted(fs.items())} for dc, fs in sorted(self.fits.items())}}

    @classmethod
    def from_dict(cls, data: dict) -> CostModel:
        if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("version") != 1:
            raise ValueError(f"not a {FORMAT} (version 1)")
        fits = {dc: {name: Fit(tuple(f["coefficients"]), tuple(f["r_range"]), tuple(f["d_range"]), int(f["n_rows"]), float(f["rms_log"]))
                     for name, f in fs.items()} for dc, fs in data["fits"].items()}
        for dc, fs in fits.items():
            for name, f in fs.items():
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
