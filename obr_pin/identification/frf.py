"""Sine-dwell estimation of a frequency response (thesis eqs. 42-43).

For one record excited at frequency f: drop everything before the analysis start (the holding
segment and a settling share of the sine), keep the last whole number of periods, and fit

    x(t) = a sin(w t) + b cos(w t) + c + d t          (w = 2 pi f)

by least squares to the input u and the output y (the one DFT bin at f, without leakage at a
frequency that is not a multiple of the record's resolution, and with a slow drift taken out by
the trend d). The phasors are X = b - j a (x = Re(X e^{jwt})) and H = Y / U. An output that does not
change over the analysed periods (a motor friction holds still: the same encoder count throughout)
gives exactly H = 0, coherence 0, which the fit leaves out.

The record is cut into blocks of whole periods; the spread of the blocks' H_m gives the standard
error of H, and the blocks give the coherence gamma^2 = |sum Y_m U_m*|^2 / (sum |U_m|^2 sum |Y_m|^2)
(1 for a noise-free linear response, lower with noise). ``distortion`` is the RMS of what the
output fit leaves (harmonics, friction's stick-slip, noise) over the RMS of its sinusoid: a
friction-dominated point shows it even when it repeats exactly (coherence 1).

A DAQ holds each torque for a period (zero-order hold), so the torque that drives the robot lags
the sampled one by half a period and is scaled by sinc(w T / 2); ``zoh=True`` undoes it, giving the
continuous-time response G(jw) = H e^{jwT/2} / sinc(wT/2) (18 deg of phase at 100 Hz and 1 kHz).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from obr_pin.errors import DataError, InputError
from obr_pin.experiment.recording import Recording
from obr_pin.identification.frf_protocol import PROTOCOL_NAME

__all__ = ["FrequencyResponse", "SineDwellEstimate", "frequency_response", "sine_dwell"]

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]
#: Blocks a record is cut into for the spread (at most; fewer if it holds fewer periods).
MAX_BLOCKS = 16
#: Fewest periods an estimate accepts (two blocks of one period each).
MIN_PERIODS = 2


@dataclass(frozen=True)
class SineDwellEstimate:
    """One frequency's estimate (see the module docstring).

    Attributes:
        frequency: [Hz].
        response: H = Y / U (complex; output unit per input unit), ZOH-corrected if asked.
        coherence: gamma^2 over the blocks [-].
        standard_error: of ``response`` (same unit), from the blocks' spread.
        distortion: output residual RMS over the output sinusoid's RMS [-].
        input_amplitude, output_amplitude: |U|, |Y| (input and output units).
        periods: whole periods analysed; blocks: blocks they were cut into.
    """

    frequency: float
    response: complex
    coherence: float
    standard_error: float
    distortion: float
    input_amplitude: float
    output_amplitude: float
    periods: int
    blocks: int


def sine_dwell(
    t: npt.ArrayLike,
    u: npt.ArrayLike,
    y: npt.ArrayLike,
    frequency: float,
    *,
    start: float = 0.0,
    period: float | None = None,
    zoh: bool = True,
    blocks: int | None = None,
    min_input_share: float = 0.05,
) -> SineDwellEstimate:
    """Estimate H(f) = Y/U from samples ``u``, ``y`` at times ``t`` [s] (module docstring).

    Args:
        t: (N,) sample times [s], uniformly spaced.
        u, y: (N,) input and output.
        frequency: the excitation frequency [Hz].
        start: analysis start [s]; the last whole number of periods after it is used.
        period: the sample period [s] (default: from ``t``).
        zoh: undo the zero-order hold of the input (module docstring).
        blocks: blocks for the spread (default: as many as periods, at most :data:`MAX_BLOCKS`).
        min_input_share: least share of the input's power (about its mean and trend) the sinusoid
            at ``frequency`` must carry; below it the record lacks the frequency. 0 accepts any
            non-zero input (a closed loop may cancel most of its input near an open-loop resonance).

    Raises:
        DataError: NaN or infinite samples, times not uniformly increasing, fewer than
            :data:`MIN_PERIODS` periods after ``start``, a frequency at or above the Nyquist
            frequency, or an input without a sinusoid at ``frequency`` (the record lacks it).
        InputError: malformed arguments.
    """
    times = np.asarray(t, dtype=float)
    inputs, outputs = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    if times.ndim != 1 or inputs.shape != times.shape or outputs.shape != times.shape:
        raise InputError(f"t, u and y must be 1-D of one length, not {times.shape}, {inputs.shape}, {outputs.shape}")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(inputs)) and np.all(np.isfinite(outputs))):
        raise DataError("the record has NaN or infinite samples")
    if times.size < 4:
        raise DataError(f"a record of {times.size} samples is too short for a sine fit")
    steps = np.diff(times)
    sample = float(np.median(steps)) if period is None else float(period)
    if not (sample > 0 and np.all(np.abs(steps - sample) <= 1e-6 * sample + 1e-12)):
        raise DataError("the record's times must increase by one sample period throughout")
    if not (isinstance(frequency, int | float) and math.isfinite(frequency) and frequency > 0):
        raise InputError(f"frequency must be a positive number [Hz], not {frequency!r}")
    frequency = float(frequency)
    if frequency >= 0.5 / sample:
        raise DataError(f"{frequency:g} Hz is at or above the Nyquist frequency {0.5 / sample:g} Hz of the record")
    per_period = 1.0 / (frequency * sample)  # samples in one period (not an integer in general)
    first = int(np.searchsorted(times, start - 0.5 * sample))
    available = times.size - first
    periods = math.floor(available / per_period + 1e-9)
    if periods < MIN_PERIODS:
        raise DataError(
            f"{available * sample:.3g} s after {start:g} s hold {available / per_period:.2f} periods of "
            f"{frequency:g} Hz; the estimate needs at least {MIN_PERIODS}"
        )
    count = min(periods, MAX_BLOCKS) if blocks is None else int(blocks)
    if not 2 <= count <= periods:
        raise InputError(f"blocks must be in [2, {periods}] for {periods} periods, not {blocks!r}")
    used = round(periods * per_period)
    begin = times.size - used
    window = slice(begin, times.size)
    # referred to the window's first sample: an output that does not change over the window (a motor
    # held by friction, every encoder count the same) then fits to exactly Y = 0 instead of round-off
    # (~1e-17 rad) whose blocks can look coherent by chance
    outputs = outputs - outputs[begin]
    tw = times[window] - times[begin]
    omega = 2 * math.pi * frequency
    basis = np.column_stack([np.sin(omega * tw), np.cos(omega * tw), np.ones(used), tw - tw.mean()])
    coefficients, *_ = np.linalg.lstsq(basis, np.column_stack([inputs[window], outputs[window]]), rcond=None)
    u_phasor = complex(coefficients[1, 0], -coefficients[0, 0])
    y_phasor = complex(coefficients[1, 1], -coefficients[0, 1])
    residual = outputs[window] - basis @ coefficients[:, 1]
    u_residual = inputs[window] - basis @ coefficients[:, 0]
    sine_power, other_power = abs(u_phasor) ** 2 / 2, float(np.mean(u_residual**2))
    if sine_power == 0.0 or sine_power < min_input_share * (sine_power + other_power):
        raise DataError(
            f"the input holds no sinusoid at {frequency:g} Hz (amplitude {abs(u_phasor):.3g} against a residual RMS "
            f"{math.sqrt(other_power):.3g}): the record lacks this frequency"
        )
    correction = _zoh(omega, sample) if zoh else 1.0
    response = y_phasor / u_phasor * correction
    sine_rms = abs(y_phasor) / math.sqrt(2)
    distortion = math.sqrt(float(np.mean(residual**2))) / sine_rms if sine_rms > 0 else math.inf
    # blocks of whole periods (boundaries rounded to samples)
    edges = np.round(np.linspace(0, periods, count + 1) * per_period).astype(int)
    u_blocks, y_blocks = np.empty(count, complex), np.empty(count, complex)
    for m in range(count):
        part = slice(begin + edges[m], begin + edges[m + 1])
        tb = times[part] - times[begin]
        local = np.column_stack([np.sin(omega * tb), np.cos(omega * tb), np.ones(tb.size), tb - tb.mean()])
        c, *_ = np.linalg.lstsq(local, np.column_stack([inputs[part], outputs[part]]), rcond=None)
        u_blocks[m], y_blocks[m] = complex(c[1, 0], -c[0, 0]), complex(c[1, 1], -c[0, 1])
    cross = np.sum(y_blocks * np.conj(u_blocks))
    power = float(np.sum(np.abs(u_blocks) ** 2) * np.sum(np.abs(y_blocks) ** 2))
    coherence = float(abs(cross) ** 2 / power) if power > 0 else 0.0
    if np.any(u_blocks == 0):
        raise DataError(f"a block of the record has no input at {frequency:g} Hz")
    ratios = y_blocks / u_blocks * correction
    spread = float(np.sum(np.abs(ratios - ratios.mean()) ** 2) / (count - 1))
    standard_error = math.sqrt(spread / count)
    return SineDwellEstimate(
        frequency=frequency,
        response=complex(response),
        coherence=min(coherence, 1.0),
        standard_error=standard_error,
        distortion=distortion,
        input_amplitude=abs(u_phasor),
        output_amplitude=abs(y_phasor),
        periods=periods,
        blocks=count,
    )


def _zoh(omega: float, sample: float) -> complex:
    """G / H_sampled for an input held over each sample period: e^{jwT/2} / sinc(wT/2)."""
    half = 0.5 * omega * sample
    return complex(np.exp(1j * half)) * (half / math.sin(half))


@dataclass(frozen=True)
class FrequencyResponse:
    """A measured frequency response (like python-control's ``FrequencyResponseData``).

    Attributes:
        frequencies: (K,) [Hz], increasing.
        response: (K,) complex H (output unit per input unit).
        coherence: (K,) [-]; standard_error: (K,) of ``response``; distortion: (K,) [-].
        input_amplitude, output_amplitude: (K,).
        axis: the excited axis (1-5) or None; input, output: what H relates (descriptions with units).
        sources: the recordings' names, one per frequency.
    """

    frequencies: FloatArray
    response: ComplexArray
    coherence: FloatArray
    standard_error: FloatArray
    distortion: FloatArray
    input_amplitude: FloatArray
    output_amplitude: FloatArray
    axis: int | None = None
    input: str = "input"
    output: str = "output"
    sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        f = np.asarray(self.frequencies, dtype=float)
        if f.ndim != 1 or f.size < 1 or not np.all(np.isfinite(f)) or np.any(f <= 0) or np.any(np.diff(f) <= 0):
            raise DataError("frequencies must be positive, finite and strictly increasing")
        object.__setattr__(self, "frequencies", f)
        object.__setattr__(self, "response", np.asarray(self.response, dtype=complex))
        for name in ("coherence", "standard_error", "distortion", "input_amplitude", "output_amplitude"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        for name in ("response", "coherence", "standard_error", "distortion", "input_amplitude", "output_amplitude"):
            value = getattr(self, name)
            if value.shape != f.shape:
                raise DataError(f"{name} has shape {value.shape}, the frequencies {f.shape}")
        if not np.all(np.isfinite(self.response)):
            raise DataError("the response has NaN or infinite values")
        object.__setattr__(self, "sources", tuple(self.sources))

    @classmethod
    def from_estimates(cls, estimates: Iterable[SineDwellEstimate], **labels: Any) -> FrequencyResponse:
        """Stack single-frequency estimates (sorted by frequency)."""
        items = sorted(estimates, key=lambda e: e.frequency)
        if not items:
            raise DataError("no estimates to stack")
        column = lambda name: [getattr(e, name) for e in items]  # noqa: E731
        return cls(
            np.array(column("frequency")), np.array(column("response")), np.array(column("coherence")),
            np.array(column("standard_error")), np.array(column("distortion")),
            np.array(column("input_amplitude")), np.array(column("output_amplitude")), **labels,
        )  # fmt: skip

    @property
    def omega(self) -> FloatArray:
        """(K,) angular frequencies [rad/s]."""
        return 2 * np.pi * self.frequencies

    @property
    def magnitude(self) -> FloatArray:
        return np.abs(self.response)

    @property
    def phase(self) -> FloatArray:
        """(K,) unwrapped phase [rad]."""
        return np.unwrap(np.angle(self.response))

    @property
    def relative_error(self) -> FloatArray:
        """(K,) standard error over |H| [-] (inf where H = 0: a motor that did not move)."""
        magnitude = np.abs(self.response)
        return np.divide(self.standard_error, magnitude, out=np.full(magnitude.shape, np.inf), where=magnitude > 0)

    def at(self, frequency: float, *, tolerance: float = 1e-9) -> complex:
        """H at one measured frequency [Hz].

        Raises:
            DataError: the response was not measured there (within ``tolerance`` relative).
        """
        index = int(np.argmin(np.abs(self.frequencies - frequency)))
        if abs(self.frequencies[index] - frequency) > tolerance * frequency:
            raise DataError(
                f"the response has no {frequency:g} Hz (nearest {self.frequencies[index]:g} Hz); "
                f"measured {self.frequencies.size} frequencies from {self.frequencies[0]:g} "
                f"to {self.frequencies[-1]:g} Hz"
            )
        return complex(self.response[index])

    def select(self, mask: npt.ArrayLike) -> FrequencyResponse:
        """The response at the frequencies where ``mask`` (K,) bool is true."""
        keep = np.asarray(mask, dtype=bool)
        if keep.shape != self.frequencies.shape or not np.any(keep):
            raise InputError("mask must be (K,) booleans selecting at least one frequency")
        pick = lambda name: getattr(self, name)[keep]  # noqa: E731
        return FrequencyResponse(
            pick("frequencies"), pick("response"), pick("coherence"), pick("standard_error"), pick("distortion"),
            pick("input_amplitude"), pick("output_amplitude"), axis=self.axis, input=self.input, output=self.output,
            sources=tuple(s for s, k in zip(self.sources, keep, strict=False) if k),
        )  # fmt: skip

    def to_control(self) -> Any:
        """A ``control.FrequencyResponseData`` (python-control must be installed)."""
        import control

        return control.FrequencyResponseData(self.response, self.omega)

    def to_json(self) -> dict[str, Any]:
        return {
            "axis": self.axis,
            "input": self.input,
            "output": self.output,
            "frequencies_hz": self.frequencies.tolist(),
            "response_real": self.response.real.tolist(),
            "response_imag": self.response.imag.tolist(),
            "coherence": self.coherence.tolist(),
            "standard_error": self.standard_error.tolist(),
            "distortion": self.distortion.tolist(),
        }


def frequency_response(
    recordings: Iterable[Recording], *, axis: int | None = None, zoh: bool = True
) -> FrequencyResponse:
    """The collocated response of one axis from sine-dwell recordings of
    :func:`~obr_pin.identification.frf_protocol.frf_experiments`: applied motor torque [N m] ->
    motor angle [rad] (``counts * 2 pi / counts_per_revolution``), in rad/(N m).

    Args:
        recordings: the axis's recordings (one per frequency; any order); others are refused.
        axis: the excited axis (1-5); default: the recordings'.
        zoh: undo the DAQ's zero-order hold (module docstring).

    Raises:
        DataError: a recording of another protocol or axis, a crashed or partial run, two at one
            frequency, or any :func:`sine_dwell` error (named by recording).
    """
    estimates, names = [], []
    for recording in recordings:
        if not isinstance(recording, Recording):
            raise InputError(f"recordings must be Recording objects, not {type(recording).__name__}")
        meta = recording.metadata
        if meta.get("protocol") != PROTOCOL_NAME:
            raise DataError(f"{recording.name!r} is not a sine-dwell recording (protocol {meta.get('protocol')!r})")
        if axis is None:
            axis = int(meta["axis"])
        if int(meta["axis"]) != axis:
            raise DataError(f"{recording.name!r} excites axis {meta['axis']}, not axis {axis}")
        if "partial" in meta or recording.events_of("crash"):
            raise DataError(f"{recording.name!r} did not run to its end ({meta.get('partial') or 'crash'})")
        if recording.limited[:, axis - 1].any():
            raise DataError(f"{recording.name!r}: the amplifier limited the excited axis's torque")
        sine_start = float(meta["zero_duration"])
        start = sine_start + float(meta["settle_fraction"]) * float(meta["sine_duration"])
        counts_per_revolution = recording.conversion.counts_per_revolution
        encoder_angle = recording.counts[:, axis - 1] * (2 * math.pi / counts_per_revolution)
        try:
            estimate = sine_dwell(
                recording.t, recording.applied[:, axis - 1], encoder_angle, float(meta["frequency_hz"]),
                start=start, period=recording.period, zoh=zoh, min_input_share=0.0,
            )  # fmt: skip
        except DataError as error:
            raise DataError(f"{recording.name!r}: {error}") from None
        estimates.append(estimate)
        names.append((estimate.frequency, recording.name))
    if not estimates:
        raise DataError("no recordings to estimate a frequency response from")
    frequencies = sorted(e.frequency for e in estimates)
    if len(set(frequencies)) != len(frequencies):
        raise DataError("two recordings excite the same frequency")
    return FrequencyResponse.from_estimates(
        estimates,
        axis=axis,
        input=f"motor torque of axis {axis} [N m]",
        output=f"motor angle of axis {axis} [rad]",
        sources=_sorted_names(names),
    )


def _sorted_names(pairs: Sequence[tuple[float, str]]) -> tuple[str, ...]:
    return tuple(name for _, name in sorted(pairs))
