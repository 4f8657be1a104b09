"""The base-parameter fit's regression model: the design prior on the inertial parameters, the
friction columns that are linear in the friction levels, and the design matrix of both.

Contract: :class:`InertialPrior` gives the prior covariance of the closed chain's base parameters;
:class:`FrictionShape` the six friction columns per axis (:data:`FRICTION_TERMS`) at fixed Stribeck
and saturation speeds, and the :class:`~obr_pin.sim.friction.DriveFriction` of fitted levels;
:func:`design_matrix` the link-side rows ``[Y_base, friction / r]`` (thesis ch. V.3 and
:mod:`obr_pin.identification.base_parameters`). Nothing here fits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.errors import InputError
from obr_pin.experiment import AXES
from obr_pin.identification.model import DynamicsModel
from obr_pin.identification.regressor import BaseParameterStructure, ClosedChainRegressor
from obr_pin.sim.friction import DriveFriction

__all__ = ["FRICTION_TERMS", "FrictionShape", "InertialPrior", "design_matrix"]

FloatArray = npt.NDArray[np.float64]
#: Friction columns per axis: Coulomb, Stribeck excess and viscous, for positive then negative speed.
FRICTION_TERMS = ("coulomb+", "stribeck+", "viscous+", "coulomb-", "stribeck-", "viscous-")


@dataclass(frozen=True)
class InertialPrior:
    """Design tolerances of the inertial parameters (one standard deviation), a prior for the fit.

    Chosen as broad tolerances of a CAD-described, machined assembly with purchased parts (not
    fitted to any robot): masses 10 %, centres of mass 3 mm per axis, rotational inertias about the
    centre of mass 20 %, rotor inertias 10 % (datasheet class); friction levels 20 mN m (motor
    side, several times the bare motors' 2 mN m).

    Raises:
        InputError: a tolerance is not positive and finite, fewer than 20 draws, a negative seed.
    """

    mass: float = 0.10
    com: float = 0.003
    inertia: float = 0.20
    rotor: float = 0.10
    friction: float = 0.02
    samples: int = 400
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("mass", "com", "inertia", "rotor", "friction"):
            value = getattr(self, name)
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not number or not math.isfinite(value) or value <= 0:
                raise InputError(f"InertialPrior.{name} must be a positive finite tolerance, not {value!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 20:
            raise InputError(f"InertialPrior.samples must be an integer >= 20 (draws), not {self.samples!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"InertialPrior.seed must be a non-negative integer, not {self.seed!r}")

    def parameter_covariance(
        self, regressor: ClosedChainRegressor, model: DynamicsModel
    ) -> tuple[FloatArray, FloatArray]:
        """Mean and covariance of the parameter vector p (Monte Carlo over the tolerances, per body)."""
        rng = np.random.default_rng(self.seed)
        armature = model.rotor_inertia / model.gear_ratio**2
        mean = regressor.parameters(model.robot.model, armature)
        covariance = np.zeros((mean.size, mean.size))
        for index, joint in enumerate(regressor.joints):
            inertia = model.robot.model.inertias[joint]
            draws = []
            for _ in range(self.samples):
                scale = 1.0 + self.mass * rng.standard_normal()
                lever = inertia.lever + self.com * rng.standard_normal(3)
                # a scale, like the mass's, kept positive (a tolerance near 1 would draw negative inertias)
                rotational = inertia.inertia * abs(1.0 + self.inertia * rng.standard_normal())
                draws.append(pin.Inertia(inertia.mass * abs(scale), lever, rotational).toDynamicParameters())
            block = slice(10 * index, 10 * index + 10)
            covariance[block, block] = np.cov(np.array(draws).T)
        rotors = slice(10 * len(regressor.joints), mean.size)
        covariance[rotors, rotors] = np.diag((self.rotor * armature) ** 2)
        return mean, covariance


@dataclass(frozen=True)
class FrictionShape:
    """The nonlinear speeds of the friction law that the linear fit holds fixed, (5,) each [rad/s,
    motor side]: Stribeck speed and saturation speed."""

    stribeck_speed: FloatArray
    saturation_speed: FloatArray
    regularisation_speed: float = 0.05

    @classmethod
    def first_guess(cls) -> FrictionShape:
        """Before any friction fit: a Stribeck speed of 2 rad/s and a saturation at 10 rad/s of
        motor speed (a guess of the order the thesis's curves level off at; the DOB fit replaces it)."""
        return cls(np.full(AXES, 2.0), np.full(AXES, 10.0))

    @classmethod
    def of(cls, friction: DriveFriction) -> FrictionShape:
        return cls(friction.stribeck_speed.copy(), friction.saturation_speed.copy(), friction.regularisation_speed)

    def columns(self, speed: FloatArray) -> FloatArray:
        """Friction regressor (n, 5, 6) [N m per N m of level, motor side] at motor speeds (n, 5)."""
        w = np.asarray(speed, dtype=float)
        sign = np.tanh(w / self.regularisation_speed)
        stribeck = sign * np.exp(-((w / self.stribeck_speed) ** 2))
        viscous = self.saturation_speed * np.tanh(w / self.saturation_speed)
        positive = (w > 0.0).astype(float)
        negative = 1.0 - positive
        terms = [sign, stribeck, viscous]
        return np.stack([t * positive for t in terms] + [t * negative for t in terms], axis=-1)

    def law(self, coefficients: FloatArray) -> DriveFriction:
        """The DriveFriction of levels (5, 6) in :data:`FRICTION_TERMS` order (negative levels clipped to 0)."""
        c = np.maximum(np.asarray(coefficients, dtype=float), 0.0)
        coulomb = c[:, [0, 3]]
        return DriveFriction(
            coulomb,
            coulomb + c[:, [1, 4]],
            c[:, [2, 5]],
            self.stribeck_speed,
            self.saturation_speed,
            self.regularisation_speed,
        )


def design_matrix(
    regressor: ClosedChainRegressor,
    structure: BaseParameterStructure,
    theta: FloatArray,
    dtheta: FloatArray,
    ddtheta: FloatArray,
    friction_columns: FloatArray,
    gear_ratio: FloatArray,
) -> FloatArray:
    """(n, 5, r + 30) link-side rows: the base regressor, then friction columns (n, 5, 6) / r, six
    per axis."""
    base = regressor.stack(theta, dtheta, ddtheta)[:, :, structure.independent]
    friction = friction_columns / gear_ratio[None, :, None]
    n = theta.shape[0]
    blocks = np.zeros((n, AXES, 6 * AXES))
    for axis in range(AXES):
        blocks[:, axis, 6 * axis : 6 * axis + 6] = friction[:, axis]
    return np.concatenate([base, blocks], axis=2)
