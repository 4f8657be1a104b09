"""The record of a simulation run, saved and loaded atomically (``.npz`` + JSON metadata)."""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from obr_pin.errors import InputError, ParameterError
from obr_pin.io import write_atomic, write_text_atomic

__all__ = ["Log"]

FloatArray = npt.NDArray[np.float64]
_SERIES = ("t", "reference", "measured", "theta", "dtheta", "motor_angle", "command", "applied", "saturated")
_TIPS = ("tip_t", "tip_true", "tip_measured")
_FORMAT = "obr-pin simulation log 1"


@dataclass
class Log:
    """One run, sampled at the control period. Angles in rad, torques in N m, tips in m ({B}).

    Attributes:
        t: (N,) time [s].
        reference: (N, 5) the reference given to the controller.
        measured: (N, 5) link angles from the encoders (nominal gear ratios), what the controller saw.
        theta, dtheta: (N, 5) true link angles and speeds.
        motor_angle: (N, 5) true motor angles (motor side).
        command: (N, 5) motor torques the controller asked for.
        applied: (N, 5) motor torques the drives applied during the period (one sample late, saturated).
        saturated: (N, 5) whether ``applied`` in that period was clipped at the peak torque (so row k
            flags the command of row k - 1).
        tip_t, tip_true, tip_measured: (M,) times and (M, 3) needle tips, true and from the encoders
            through the nominal model (NaN where the nominal model cannot close that pose).
        metadata: parameters (``model_overrides``: the xacro arguments of the simulated robot), seed,
            periods, ``drift_max_m`` (the state's largest loop residual, checked every 10
            periods) and ``step_excursion_max_m`` (the largest within an integration step, before
            the pull-back) [m], the crash if any.
    """

    t: FloatArray
    reference: FloatArray
    measured: FloatArray
    theta: FloatArray
    dtheta: FloatArray
    motor_angle: FloatArray
    command: FloatArray
    applied: FloatArray
    saturated: npt.NDArray[np.bool_]
    tip_t: FloatArray
    tip_true: FloatArray
    tip_measured: FloatArray
    metadata: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def allocate(cls, samples: int, *, tip_every: int) -> Log:
        """An empty log for ``samples`` control periods."""
        if samples < 1 or tip_every < 1:
            raise InputError(f"a log needs at least one sample and tip_every >= 1, not {samples}, {tip_every}")
        five = lambda: np.zeros((samples, 5))  # noqa: E731
        tips = (samples + tip_every - 1) // tip_every
        return cls(
            t=np.zeros(samples),
            reference=five(),
            measured=five(),
            theta=five(),
            dtheta=five(),
            motor_angle=five(),
            command=five(),
            applied=five(),
            saturated=np.zeros((samples, 5), dtype=bool),
            tip_t=np.zeros(tips),
            tip_true=np.zeros((tips, 3)),
            tip_measured=np.zeros((tips, 3)),
            metadata={"tip_every": tip_every},
        )

    def record(self, k: int, t: float, reference, measured, theta, dtheta, motor_angle, command) -> None:
        """Store sample k."""
        self.t[k] = t
        self.reference[k], self.measured[k], self.theta[k] = reference, measured, theta
        self.dtheta[k], self.motor_angle[k], self.command[k] = dtheta, motor_angle, command

    def record_applied(self, k: int, applied: FloatArray, saturated: npt.NDArray[np.bool_]) -> None:
        """Store what the drives applied during period k."""
        self.applied[k], self.saturated[k] = applied, saturated

    def record_tip(self, j: int, t: float, true: FloatArray, measured: FloatArray) -> None:
        """Store the j-th tip sample."""
        self.tip_t[j], self.tip_true[j], self.tip_measured[j] = t, true, measured

    def truncate(self, samples: int, *, crash: str) -> None:
        """Keep the first ``samples`` samples (the run stopped: ``crash`` says why)."""
        for name in _SERIES:
            setattr(self, name, getattr(self, name)[:samples])
        tips = (samples + self.metadata["tip_every"] - 1) // self.metadata["tip_every"]
        for name in _TIPS:
            setattr(self, name, getattr(self, name)[:tips])
        self.metadata["crash"] = crash

    def head(self, samples: int) -> Log:
        """A copy of the first ``samples`` samples (for checkpoints of a running simulation)."""
        tips = (samples + self.metadata["tip_every"] - 1) // self.metadata["tip_every"]
        values = {name: getattr(self, name)[:samples].copy() for name in _SERIES}
        values.update({name: getattr(self, name)[:tips].copy() for name in _TIPS})
        return Log(**values, metadata=dict(self.metadata))

    def torque_rms(self) -> FloatArray:
        """RMS of the applied motor torques over the run, per axis [N m]: compare with the motors'
        nominal (continuous, thermal) torque, ``metadata["nominal_torque"]``."""
        return np.sqrt(np.mean(self.applied**2, axis=0))

    def over_nominal(self) -> npt.NDArray[np.bool_]:
        """Axes whose RMS torque exceeded the motor's nominal torque (a thermal overload)."""
        return self.torque_rms() > np.asarray(self.metadata["nominal_torque"])

    def tip_error(self) -> FloatArray:
        """|measured - true| needle tip [m] at the tip samples."""
        return np.linalg.norm(self.tip_measured - self.tip_true, axis=1)

    def save(self, path: str | os.PathLike[str]) -> tuple[Path, Path]:
        """Write ``path`` (.npz) and ``path`` with .json (metadata), each atomically.

        ``path`` may end in .npz or .json or in neither (``run_0.5Hz`` gives ``run_0.5Hz.npz``)."""
        base = _base(path)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **{name: getattr(self, name) for name in (*_SERIES, *_TIPS)})
        data_path = write_atomic(base.with_name(base.name + ".npz"), lambda file: file.write(buffer.getvalue()))
        meta = {"format": _FORMAT, **self.metadata}
        text = json.dumps(meta, indent=2, default=str) + "\n"
        meta_path = write_text_atomic(base.with_name(base.name + ".json"), text)
        return data_path, meta_path

    @classmethod
    def load(cls, path: str | Path) -> Log:
        """Read a log written by :meth:`save`.

        Raises:
            ParameterError: a file is missing, is not such a log, or its arrays do not fit together.
        """
        base = _base(path)
        data_path, meta_path = base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")
        try:
            meta = json.loads(meta_path.read_text())
            with np.load(data_path) as arrays:  # no pickles: object arrays raise here
                missing = [name for name in (*_SERIES, *_TIPS) if name not in arrays]
                values = {name: np.asarray(arrays[name]) for name in (*_SERIES, *_TIPS) if name in arrays}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as error:
            raise ParameterError(f"cannot read the log {base}: {error}") from None
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT:
            found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
            raise ParameterError(f"{meta_path} is not an obr-pin simulation log (format {found!r})")
        if missing:
            raise ParameterError(f"{data_path} lacks {missing}")
        samples, tips = len(values["t"]), len(values["tip_t"])
        shapes = {name: (samples, 5) for name in _SERIES} | {"t": (samples,), "tip_t": (tips,)}
        shapes |= {"tip_true": (tips, 3), "tip_measured": (tips, 3)}
        wrong = {name: values[name].shape for name, shape in shapes.items() if values[name].shape != shape}
        if wrong:
            raise ParameterError(f"{data_path}: arrays of the wrong shape {wrong} for {samples} samples, {tips} tips")
        meta.pop("format")
        return cls(**values, metadata=meta)


def _base(path: str | os.PathLike[str]) -> Path:
    """``path`` without a .npz or .json suffix (other dots belong to the name)."""
    base = Path(path)
    return base.with_suffix("") if base.suffix in (".npz", ".json") else base
