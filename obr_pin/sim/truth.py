"""What a simulated run really did: the truth record that only graders and tests open.

A :class:`TruthRecord` pairs with a :class:`~obr_pin.experiment.recording.Recording` by its
``run_id``: the true link angles and speeds, motor angles and speeds, tendon and stop torques at
every sample, the true needle tip every ``tip_every`` samples, the complete parameter set of the
simulated robot (:meth:`~obr_pin.sim.parameters.PlantParameters.to_json`), the loop-closure
figures and the crash if any. Identification and control code never imports this module (an
import contract in ``.ci/run`` checks it).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from obr_pin.errors import DataError, InputError
from obr_pin.frozen import FrozenDict
from obr_pin.io import read_archive, write_archive

__all__ = ["TruthRecord", "truth_path"]

FloatArray = npt.NDArray[np.float64]
_KIND = "obr-pin truth record"
_FORMAT = 1
_SERIES = ("theta", "dtheta", "motor_angle", "motor_speed", "tendon_torque", "stop_torque")


@dataclass(frozen=True)
class TruthRecord:
    """The true state of a simulated run (SI units; see the module docstring).

    Attributes:
        run_id: the paired recording's ``run_id``.
        name: the experiment's name.
        t: (N,) [s] the samples' times, as in the recording.
        theta, dtheta: (N, 5) true link angles [rad] and speeds [rad/s].
        motor_angle, motor_speed: (N, 5) true motor angles [rad, absolute] and speeds [rad/s].
        tendon_torque, stop_torque: (N, 5) link-side torques of the tendons and of the stops [N m].
        tip_t, tip: (M,) [s] and (M, 3) [m, {B}] the true needle tip.
        parameters: the simulated robot's parameter set (JSON form).
        facts: loop-closure figures (``drift_max_m``, ``step_excursion_max_m``,
            ``velocity_error_max``), energy (``work_in_j``, ``dissipated_j``), ``crash``,
            ``compiled_periods`` (how many periods ran in the compiled loop, :mod:`obr_pin.sim.segment`).
    """

    run_id: str
    name: str
    t: FloatArray
    theta: FloatArray
    dtheta: FloatArray
    motor_angle: FloatArray
    motor_speed: FloatArray
    tendon_torque: FloatArray
    stop_torque: FloatArray
    tip_t: FloatArray
    tip: FloatArray
    parameters: Mapping[str, Any]
    facts: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise DataError("truth t must be (N,) finite and strictly increasing")
        object.__setattr__(self, "t", t)
        for name in _SERIES:
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (t.size, 5):
                raise DataError(f"truth {name} must be ({t.size}, 5), not {value.shape}")
            object.__setattr__(self, name, value)
        tip_t, tip = np.asarray(self.tip_t, dtype=float), np.asarray(self.tip, dtype=float)
        if tip_t.ndim != 1 or tip.shape != (tip_t.size, 3):
            raise DataError("truth tip must be (M, 3) with tip_t (M,)")
        object.__setattr__(self, "tip_t", tip_t)
        object.__setattr__(self, "tip", tip)
        object.__setattr__(self, "parameters", FrozenDict(dict(self.parameters)))
        object.__setattr__(self, "facts", FrozenDict(dict(self.facts)))

    @property
    def crash(self) -> str | None:
        """Why the run ended early, or None."""
        value = self.facts.get("crash")
        return None if value is None else str(value)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write to ``path`` (one ``.npz`` archive, atomically; ``.truth.npz`` is added if missing)."""
        arrays = {name: getattr(self, name) for name in ("t", *_SERIES, "tip_t", "tip")}
        header = {
            "format": _FORMAT,
            "run_id": self.run_id,
            "name": self.name,
            "parameters": dict(self.parameters),
            "facts": dict(self.facts),
        }
        return write_archive(truth_path(path), arrays, header, kind=_KIND)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TruthRecord:
        """Read a truth record (``path`` as given to :meth:`save`, or the recording's path).

        Raises:
            DataError: missing, corrupt or not a truth record.
        """
        source = truth_path(path)
        arrays, header = read_archive(source, kind=_KIND)
        if header.get("format") != _FORMAT:
            raise DataError(f"{source}: truth format {header.get('format')!r}, this library reads {_FORMAT}")
        try:
            return cls(
                run_id=str(header["run_id"]),
                name=str(header["name"]),
                parameters=header["parameters"],
                facts=header["facts"],
                **arrays,
            )
        except (KeyError, TypeError, ValueError) as error:
            raise DataError(f"{source}: not a consistent truth record ({error})") from None


def truth_path(path: str | os.PathLike[str]) -> Path:
    """The truth record's file beside a recording's: ``run.npz`` or ``run`` -> ``run.truth.npz``."""
    if not isinstance(path, str | os.PathLike) or isinstance(path, bytes) or str(path) in ("", ".", "/"):
        raise InputError(f"path must be a file path, not {path!r}", argument="path")
    target = Path(path)
    name = target.name
    if name.endswith(".truth.npz"):
        return target
    if name.endswith(".npz"):
        name = name[: -len(".npz")]
    return target.with_name(name + ".truth.npz")
