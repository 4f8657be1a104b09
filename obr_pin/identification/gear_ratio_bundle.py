"""The gear-ratio bundle adjustment: Levenberg-Marquardt on every marker sample of the stage bodies.

Contract: :class:`Bundle` evaluates the noise-normalised residuals of the marker model
``world <- stage base <- body(theta) <- planned offset + correction`` (and of the needle loop's
markers) with their analytic Jacobian, adds the priors, iterates to convergence (typed
:class:`~obr_pin.errors.FitError` otherwise), drops outliers and returns the
:class:`~obr_pin.identification.gear_ratio_estimate.GearRatioEstimate` with its covariance.
:func:`obr_pin.identification.gear_ratio.fit_gear_ratios` drives it; its module docstring states the
model.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from obr_pin.errors import FitError
from obr_pin.frozen import FrozenDict, frozen
from obr_pin.identification.gear_ratio_estimate import GearRatioEstimate, PressSegment
from obr_pin.identification.gear_ratio_loop import NeedleLoopModel
from obr_pin.identification.gear_ratio_model import (
    COMPLIANCE_PRIOR,
    FRICTION,
    FRICTION_PRIOR,
    GLOBAL,
    HOLDING_SPREAD,
    POSE,
    skew,
)
from obr_pin.identification.stage_transform import BaseRegistration

__all__ = ["Bundle"]

FloatArray = npt.NDArray[np.float64]

_OUTLIER_CHI2 = 30.7  # chi-square, 3 dof, 1e-6: a sample beyond this is not noise
_NEEDLE_PRIOR = 0.05  # [rad] one sigma of the needle offset's prior (3 deg: the data decide)


class Bundle(NeedleLoopModel):
    """The Levenberg-Marquardt fit of :mod:`obr_pin.identification.gear_ratio`'s docstring."""

    def _evaluate(self, with_jacobian: bool) -> tuple[float, FloatArray, FloatArray]:
        """Cost, J^T r and J^T J (residuals r = observed - model, noise-normalised; priors added)."""
        x = self.x
        size, nseg = self.size, self.nseg
        normal = np.zeros((size, size)) if with_jacobian else np.zeros((0, 0))
        vector = np.zeros(size)
        cost = 0.0
        phi, rate, _, inside = self._motor(x[15])
        load = self._effective_load()
        theta = self._theta(phi, load)
        theta_columns = np.concatenate([np.arange(GLOBAL), np.arange(FRICTION, FRICTION + nseg)])
        bodies = self._loop_bodies(theta, inside, with_jacobian) if self.has_loop else {}
        d_theta_all = self._d_theta(phi, rate, load) if self.has_loop and with_jacobian else None
        for index, track in enumerate(self.data.tracks):
            if track.stage == "loop":
                cost += self._loop_track(
                    index,
                    track,
                    bodies,
                    inside,
                    d_theta_all,
                    theta_columns,
                    normal if with_jacobian else None,
                    vector if with_jacobian else None,
                )[0]
                continue
            stage = track.stage
            rotation, translation = self.rotation[stage], self.translation[stage]
            e_col = self.first_marker + 6 * index
            local = track.offset + x[e_col : e_col + 3]
            bias = x[e_col + 3 : e_col + 6]
            if track.static:
                usable = track.keep.copy()
                sel = np.zeros(1, dtype=np.int64)
                poses = self.kin.poses(track.frame, np.zeros((1, 5)))
            else:
                usable = track.keep & inside[track.rows]
                if not np.any(usable):
                    continue
                sel = track.rows[usable]
                poses = self.kin.poses(track.frame, theta[sel])
            if not np.any(usable):
                continue
            point = poses.points(local)  # (n, 3) stage frame
            model = point @ rotation.T + translation + bias
            weight = track.weight[usable][:, None]
            residual = (track.observed[usable] - model) * weight
            cost += float(np.sum(residual**2))
            if not with_jacobian:
                continue
            n = point.shape[0]
            pose_cols = np.arange(POSE[stage], POSE[stage] + 6)
            columns = np.concatenate([theta_columns, pose_cols, np.arange(e_col, e_col + 6)])
            jac = np.zeros((n, 3, columns.size))
            if not track.static:
                d_theta = self._d_theta(phi[sel], rate[sel], load[sel], sel)
                d_point = np.einsum("ij,njk->nik", rotation, poses.point_jacobian(local))  # (n, 3, 5)
                jac[:, :, : theta_columns.size] = np.einsum("nik,nkp->nip", d_point, d_theta)
            base = theta_columns.size
            jac[:, :, base : base + 3] = -np.einsum("ij,njk->nik", rotation, skew(point))
            jac[:, :, base + 3 : base + 6] = np.eye(3)
            jac[:, :, base + 6 : base + 9] = np.einsum("ij,njk->nik", rotation, poses.rotation)
            jac[:, :, base + 9 : base + 12] = np.eye(3)
            jac *= weight[:, :, None]
            flat = jac.reshape(3 * n, columns.size)
            normal[np.ix_(columns, columns)] += flat.T @ flat
            vector[columns] += flat.T @ residual.reshape(-1)
        prior_cost, prior_vector, prior_normal = self._priors()
        cost += prior_cost
        if with_jacobian:
            vector += prior_vector
            normal += prior_normal
        return cost, vector, normal

    def _priors(self) -> tuple[float, FloatArray, FloatArray]:
        """Cost, J^T r and J^T J of the priors: compliance, slip frictions, holding torques about
        them, placements (J^T J is diagonal but for the holding-friction coupling)."""
        x, size = self.x, self.size
        vector, normal = np.zeros(size), np.zeros((size, size))
        index = np.arange(size)
        s_sigma = COMPLIANCE_PRIOR * self.prior_s
        s_res = (self.prior_s - x[10:15]) / s_sigma
        vector[10:15] += s_res / s_sigma
        normal[index[10:15], index[10:15]] += 1.0 / s_sigma**2
        f_mean, f_sigma = FRICTION_PRIOR
        levels = slice(self.first_level, self.first_needle)
        f_res = (f_mean - x[levels]) / f_sigma
        vector[levels] += f_res / f_sigma
        normal[index[levels], index[levels]] += 1.0 / f_sigma**2
        cost = float(s_res @ s_res + f_res @ f_res)
        needle = slice(self.first_needle, self.first_marker)  # a weak prior: it matters only without loop markers
        n_res = (self.needle.offset - x[needle]) / _NEEDLE_PRIOR
        vector[needle] += n_res / _NEEDLE_PRIOR
        normal[index[needle], index[needle]] += 1.0 / _NEEDLE_PRIOR**2
        cost += float(n_res @ n_res)
        for j in range(self.nseg):  # h_j = d_j f_(axis, sign d_j) + spread
            d = self.seg_direction[j]
            h_col = FRICTION + j
            f_col = self.first_level + 2 * int(self.seg_axis[j]) + (0 if d > 0 else 1)
            res = (d * x[f_col] - x[h_col]) / HOLDING_SPREAD
            jac = {h_col: 1.0 / HOLDING_SPREAD, f_col: -d / HOLDING_SPREAD}  # d(model)/dp, model = h/sigma
            cost += res * res
            for a_col, a_val in jac.items():
                vector[a_col] += a_val * res
                for b_col, b_val in jac.items():
                    normal[a_col, b_col] += a_val * b_val
        markers = x[self.first_marker :].reshape(-1, 6)
        sigma = np.tile(np.array([self.sigma_p] * 3 + [self.sigma_b] * 3), markers.shape[0])
        values = markers.reshape(-1)
        cost += float(np.sum((values / sigma) ** 2))
        vector[self.first_marker :] += -values / sigma**2
        normal[index[self.first_marker :], index[self.first_marker :]] += 1.0 / sigma**2
        return cost, vector, normal

    # -------------------------------------------------------------- iteration
    def solve(self, max_iterations: int) -> None:
        """Levenberg-Marquardt (diagonally scaled) until the Gauss-Newton decrement is below 1e-3
        in chi-square units, or 1e-9 of the cost (parameter steps far below their uncertainty)."""
        damping = 1e-4
        cost, vector, normal = self._evaluate(True)
        converged = False
        for _ in range(max_iterations):
            self.iterations += 1
            scale = np.sqrt(np.maximum(np.diag(normal), 1e-300))
            scaled = normal / np.outer(scale, scale)
            try:
                step = np.linalg.solve(scaled + damping * np.eye(self.size), vector / scale) / scale
            except np.linalg.LinAlgError:
                damping *= 10.0
                continue
            decrement = float(step @ vector)
            enough = decrement < max(1e-3, 1e-9 * cost)
            saved = self._state()
            self._apply(step)
            trial, _, _ = self._evaluate(False)
            if trial <= cost:
                cost, vector, normal = self._evaluate(True)
                damping = max(damping / 10.0, 1e-9)
                if enough:
                    converged = True
                    break
            else:
                self._restore(saved)
                if enough:
                    converged = True
                    break
                damping *= 10.0
                if damping > 1e6:
                    break
        if not converged:
            raise FitError(f"the gear-ratio fit did not converge in {max_iterations} iterations (cost {cost:.6g})")
        self.cost, _, self.hessian = self._evaluate(True)

    def reject_outliers(self) -> None:
        x = self.x
        phi, _, _, inside = self._motor(x[15])
        theta = self._theta(phi, self._effective_load())
        bodies = self._loop_bodies(theta, inside, False) if self.has_loop else {}
        for index, track in enumerate(self.data.tracks):
            if track.static:
                continue
            if track.stage == "loop":
                usable = track.keep & inside[track.rows]
                if not np.any(usable):
                    continue
                sel = track.rows[usable]
                where = np.searchsorted(bodies["rows"], sel)
                e_col = self.first_marker + 6 * index
                point = bodies[track.frame]["p"][where] + np.einsum(
                    "nij,j->ni", bodies[track.frame]["R"][where], track.offset + x[e_col : e_col + 3]
                )
                model = point @ self.rotation["back"].T + self.translation["back"] + x[e_col + 3 : e_col + 6]
                chi = np.sum(((track.observed[usable] - model) * track.weight[usable][:, None]) ** 2, axis=1)
                bad = np.flatnonzero(usable)[chi > _OUTLIER_CHI2]
                track.keep[bad] = False
                self.outliers += int(bad.size)
                continue
            usable = track.keep & inside[track.rows]
            if not np.any(usable):
                continue
            e_col = self.first_marker + 6 * index
            poses = self.kin.poses(track.frame, theta[track.rows[usable]])
            model = poses.points(track.offset + x[e_col : e_col + 3]) @ self.rotation[track.stage].T
            model += self.translation[track.stage] + x[e_col + 3 : e_col + 6]
            chi = np.sum(((track.observed[usable] - model) * track.weight[usable][:, None]) ** 2, axis=1)
            bad = np.flatnonzero(usable)[chi > _OUTLIER_CHI2]
            track.keep[bad] = False
            self.outliers += int(bad.size)

    def result(self) -> GearRatioEstimate:
        x = self.x
        try:
            covariance = np.linalg.inv(self.hessian)
        except np.linalg.LinAlgError:
            raise FitError("the gear-ratio fit's normal matrix is singular: some parameter is not identified") from None
        samples = sum(int(np.sum(t.keep)) for t in self.data.tracks)
        dof = max(3 * samples - self.size, 1)
        prior_cost = self._priors()[0]
        data_cost = self.cost - prior_cost
        chi2 = data_cost / dof
        if chi2 > 1.0:
            covariance = covariance * chi2
        variances = np.diag(covariance)
        with np.errstate(invalid="ignore"):  # a negative variance: the inverse of a numerically singular matrix
            sigma_ratio = np.sqrt(variances[5:10])
        weak = np.flatnonzero(~(sigma_ratio <= 0.01 * x[5:10]))  # NaN (not identified at all) counts as weak
        if weak.size:
            raise FitError(
                f"axes {(weak + 1).tolist()} did not move enough: their gear ratios are known to only "
                f"{(100 * sigma_ratio[weak] / x[5:10][weak]).round(2).tolist()} %"
            )
        if not np.all(np.isfinite(variances) & (variances > 0.0)):
            raise FitError(
                f"the gear-ratio fit's normal matrix is numerically singular: parameters "
                f"{np.flatnonzero(~(variances > 0.0)).tolist()} are not identified"
            )
        refined = {}
        for stage, col in POSE.items():
            transform = np.eye(4)
            transform[:3, :3], transform[:3, 3] = self.rotation[stage], self.translation[stage]
            old = self.registrations[stage]
            refined[stage] = BaseRegistration(
                base=stage,
                world_from_base=frozen(transform),
                covariance=frozen(covariance[col : col + 6, col : col + 6]),
                scatter=old.scatter,
                residuals=old.residuals,
                markers=old.markers,
                rejected=old.rejected,
                samples=old.samples,
            )
        corrections: dict[str, tuple[float, float, float]] = {}
        biases: dict[str, tuple[float, float, float]] = {}
        for i, t in enumerate(self.data.tracks):
            a, b, c, d, e, f = (float(v) for v in x[self.first_marker + 6 * i : self.first_marker + 6 * i + 6])
            corrections[t.name], biases[t.name] = (a, b, c), (d, e, f)
        keep = np.concatenate([np.arange(15), np.arange(FRICTION, self.first_needle)])
        segments = tuple(
            PressSegment(
                s.recording,
                s.axis + 1,
                s.side,
                s.direction,
                s.applied,
                s.motor,
                float(self._segment_gravity(j)),
                float(x[FRICTION + j]),
            )
            for j, s in enumerate(self.data.segments)
        )
        return GearRatioEstimate(
            gear_ratio=frozen(x[5:10]),
            theta_at_zero=frozen(x[0:5]),
            tendon_stiffness=frozen(1.0 / x[10:15]),
            covariance=frozen(covariance[np.ix_(keep, keep)]),
            clock_offset=float(x[15]),
            clock_offset_sigma=float(math.sqrt(covariance[15, 15])),
            world_from_back=refined["back"],
            world_from_front=refined["front"],
            marker_corrections=FrozenDict(corrections),
            marker_biases=FrozenDict(biases),
            segments=segments,
            slip_friction=frozen(x[self.first_level : self.first_needle].reshape(5, 2)),
            needle_offset=frozen(x[self.first_needle : self.first_marker]) if self.has_loop else None,
            needle_offset_covariance=(
                frozen(covariance[self.first_needle : self.first_marker, self.first_needle : self.first_marker])
                if self.has_loop
                else None
            ),
            placement_sigma=self.sigma_p,
            bias_sigma=self.sigma_b,
            residual_rms=float(math.sqrt(max(data_cost, 0.0) / max(samples, 1)) * self.data.sigma),
            chi2=float(chi2),
            samples=samples,
            outliers=self.outliers,
            counts_per_revolution=self.data.cpr,
            iterations=self.iterations,
        )
