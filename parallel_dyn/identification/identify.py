"""Identification of a robot's base parameters from a log: the whole chain.

``identify(robot, log)``: the log's closed motion (:mod:`.logs`), its regressor
(:mod:`.regressor`) reduced to the base parameters (:mod:`.base`), the excitation check,
ordinary and weighted least squares (:mod:`.estimate`), optionally the physically
consistent estimate (:mod:`.consistent`), the prediction error on a validation log, and
the standard parameters of an identified robot: the nominal ones corrected by the
minimum-norm change that gives the identified base parameters,
``theta = theta_0 + pinv(B) (beta - B theta_0)``, with the friction then moved, within
the same base parameters, to viscous and Coulomb values >= 0 where it came out negative
(:func:`~.consistent.dissipative_friction`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import IdentificationError
from ..model.robot import ParallelRobot
from ..tolerances import EXCITATION_COND_MAX
from ..validation import check_choice
from .base import BaseParameters, base_parameters
from .consistent import available, consistency_problems, consistent_estimate, dissipative_friction
from .estimate import Estimate, check_excitation, ols, predict_torques, whiten, wls
from .logs import Log, read_log
from .regressor import Regressor, body_names, friction_joints, regressor, standard_parameters


@dataclass
class IdentificationResult:
    """The identified model of a robot.

    Attributes:
        robot_name; actuated: the motors (n_act); base: the base parameters;
        estimate: the chosen estimate ('wls' or 'ols'); ols, wls: both;
        nominal: the nominal robot's base parameters (r,) (friction and offsets:
        robot.yaml's, else 0);
        theta: standard parameters reproducing ``estimate.beta`` (the nominal ones
        corrected by the minimum-norm change, or the consistent ones), shape (p,);
        theta_consistent: the physically consistent estimate (p,) or None;
        consistent_note: why it is absent, if it is; cond: condition number of the
        column-scaled base regressor of the log; log: the log used;
        validation: prediction error on the validation log (empty without one).
    """

    robot_name: str
    actuated: tuple[str, ...]
    base: BaseParameters
    estimate: Estimate
    ols: Estimate
    wls: Estimate
    nominal: np.ndarray
    theta: np.ndarray
    theta_consistent: np.ndarray | None
    consistent_note: str
    cond: float
    log: Log
    regressor: Regressor
    bodies: list[str]
    validation: dict = field(default_factory=dict)
    validation_log: tuple | None = None

    @property
    def beta(self) -> np.ndarray:
        return self.estimate.beta

    @property
    def names(self) -> list[str]:
        """The base parameters' short names (r)."""
        return self.base.base_names

    def predict(self, reg: Regressor, tau: np.ndarray | None = None) -> np.ndarray:
        """Torques the identified model gives along a regressor's motion, shape (n, n_act)
        (the nearest to ``tau`` satisfying the model for a redundant set)."""
        return predict_torques(self.base.base_columns(reg.W), self.beta, reg.N, tau)

    def friction(self) -> list[dict]:
        """Per one-dof joint: its viscous, Coulomb and offset values and deviations when
        each is a base parameter by itself (None where it is regrouped or absent)."""
        index = {self.base.names[i]: k for k, i in enumerate(self.base.independent)}
        alone = {self.base.names[i] for k, i in enumerate(self.base.independent)
                 if not np.any(self.base.K[k])}

        def value(name):
            k = index.get(name)
            if k is None or name not in alone:
                return None, None
            return float(self.beta[k]), float(self.estimate.std[k])
        rows = []
        for j in friction_joints_of(self):
            fv, sv = value(f"fv_{j}")
            fc, sc = value(f"fc_{j}")
            off, so = value(f"off_{j}") if j in self.actuated else (None, None)
            rows.append({"joint": j, "actuated": j in self.actuated, "viscous": fv,
                         "viscous_std": sv, "coulomb": fc, "coulomb_std": sc,
                         "offset": off, "offset_std": so})
        return rows

    def friction_section(self) -> tuple[dict, list[str]]:
        """(robot.yaml's ``friction`` section of the identified model: {joint: {viscous,
        coulomb, offset}} from ``theta``, the parameters whose negative value was set to 0
        (friction dissipates; robot.yaml refuses a negative viscous or Coulomb term)).

        With nothing set to 0, the identified robot folder's inverse dynamics is the
        identified model (:meth:`predict`) exactly."""
        reg = self.regressor
        keys = {"fv": "viscous", "fc": "coulomb", "off": "offset"}
        out: dict = {}
        clipped = []
        for name, value in zip(reg.names[reg.n_inertial:], self.theta[reg.n_inertial:]):
            prefix, joint = name.split("_", 1)
            value = float(value)
            if prefix != "off" and value < 0:
                clipped.append(name)
                value = 0.0
            if value != 0.0:
                out.setdefault(joint, {})[keys[prefix]] = value
        return out, clipped

    def summary(self) -> dict:
        """The key figures (summary.json)."""
        rel = self.estimate.rel_std
        return {
            "robot": self.robot_name, "actuated_joints": list(self.actuated),
            "method": self.estimate.method, "base_parameters": int(self.base.rank),
            "standard_parameters": len(self.base.names),
            # standard parameters in no base parameter (no effect on any motion)
            "unidentifiable": self.base.unidentifiable(),
            "condition_number": self.cond, "log": self.log.source, "log_processing": self.log.settings,
            "residual_rms": self.estimate.residual_rms.tolist(),
            "torque_noise_estimate": dict(zip(self.actuated, self.wls.sigma_tau.tolist())),
            "max_relative_std": float(np.max(rel[np.isfinite(rel)])) if np.any(np.isfinite(rel)) else None,
            "consistent_estimate": self.theta_consistent is not None,
            "consistent_note": self.consistent_note,
            "validation": self.validation,
        }


def friction_joints_of(result: IdentificationResult) -> list[str]:
    names = result.base.names
    return [n[3:] for n in names if n.startswith("fv_")]


def nominal_theta(robot: ParallelRobot, reg: Regressor) -> np.ndarray:
    """The nominal robot's parameters in the regressor's order (friction and offsets:
    robot.yaml's, else 0)."""
    theta = np.zeros(reg.p)
    theta[:reg.n_inertial] = standard_parameters(robot)
    fr = robot.friction
    if fr is not None:  # robot.yaml's friction: the nominal values
        index = {n: k for k, n in enumerate(reg.names)}
        for k, j in enumerate(fr.joints):
            for prefix, values in (("fv_", fr.viscous), ("fc_", fr.coulomb), ("off_", fr.offset)):
                if prefix + j in index:
                    theta[index[prefix + j]] = values[k]
    return theta


def minimum_norm_theta(base: BaseParameters, beta: np.ndarray, theta0: np.ndarray) -> np.ndarray:
    """theta_0 + pinv(B) (beta - B theta_0): the standard parameters nearest the nominal
    ones (each scaled by its nominal size) whose base parameters are beta."""
    B = base.B
    scale = np.maximum(np.abs(theta0), 1e-3 * max(np.abs(theta0).max(), 1e-12))
    Bs = B * scale
    return theta0 + scale * (np.linalg.pinv(Bs) @ (beta - B @ theta0))


def prediction_error(result: IdentificationResult, reg: Regressor, tau: np.ndarray) -> dict:
    """RMS and peak of measured minus predicted torques per actuator, and relative to
    the measured RMS."""
    pred = result.predict(reg, tau)
    err = tau - pred
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    ref = np.sqrt(np.mean(tau ** 2, axis=0))
    return {"rms": dict(zip(result.actuated, rms.tolist())),
            "peak": dict(zip(result.actuated, np.abs(err).max(axis=0).tolist())),
            "relative_rms": dict(zip(result.actuated, (rms / np.maximum(ref, 1e-300)).tolist()))}


def identify(robot: ParallelRobot, data: str | Path | Log, *, validate: str | Path | Log | None = None,
             method: str = "wls", consistent: bool = False, max_cond: float = EXCITATION_COND_MAX,
             base: BaseParameters | None = None, actuation: str | None = None,
             cutoff_hz: float | None = None, decimate: int | None = None,
             derivatives: str = "auto", working_mode: str | None = None,
             seed: int = 0) -> IdentificationResult:
    """Identify a robot's base parameters (and friction) from a log.

    Args:
        robot: the nominal robot (its kinematics are trusted, its inertias are not).
        data: a log (CSV or output folder, see :func:`~.logs.read_log`) or a :class:`Log`.
        validate: a second log: the prediction error on it is in ``validation``.
        method: 'wls' (default) or 'ols'; consistent: also compute the physically
            consistent estimate (cvxpy) and use it for ``theta`` when the minimum-norm
            correction is not a rigid body.
        max_cond: largest accepted condition number (:data:`EXCITATION_COND_MAX`).
        base: base parameters already computed (default: :func:`base_parameters`).
        actuation, cutoff_hz, decimate, derivatives, working_mode: see ``read_log``.
    Raises:
        IdentificationError: a bad log, or one that does not excite the base parameters
        (their names in ``.parameters``).
    """
    check_choice("method", method, ("wls", "ols"))
    opts = dict(actuation=actuation, cutoff_hz=cutoff_hz, decimate=decimate,
                derivatives=derivatives, working_mode=working_mode)
    log = data if isinstance(data, Log) else read_log(robot, data, **opts)
    bp = base if base is not None else base_parameters(robot, log.actuated, seed=seed,
                                                       working_mode=working_mode)
    reg = regressor(robot, log.motion, log.actuated)
    Wb = bp.base_columns(reg.W)
    y = reg.lhs(log.tau)
    cond = check_excitation(Wb.reshape(-1, bp.rank), bp.base_names, max_cond=max_cond,
                            reference_rms=bp.column_rms)
    e_ols = ols(Wb, y)
    e_wls = wls(Wb, y, reg.N, first=e_ols)
    est = e_wls if method == "wls" else e_ols
    theta0 = nominal_theta(robot, reg)
    theta = minimum_norm_theta(bp, est.beta, theta0)
    bodies = body_names(robot)
    nb = robot.model.njoints - 1
    theta_c, note = None, ""

    def fitted():
        s2 = e_wls.sigma_tau ** 2 if method == "wls" else np.ones(len(log.actuated))
        Ww, yw = whiten(Wb, y, reg.N, np.maximum(s2, 1e-300))
        return consistent_estimate(Ww.reshape(-1, bp.rank), yw.reshape(-1), bp.B, theta0,
                                   nb, len(friction_joints(robot)))
    if consistent:
        note = available() or ""
        if not note:
            theta_c = fitted()
    else:
        note = "not requested"
    bad = consistency_problems(theta[:10 * nb], bodies)
    source = "nominal + minimum-norm correction"
    if bad and available() is None:
        try:
            theta = consistent_estimate(None, None, bp.B, theta0, nb, len(friction_joints(robot)),
                                        beta=est.beta)
            source = "rigid bodies nearest the nominal ones with the identified base parameters"
        except IdentificationError as exc:
            try:
                theta_c = fitted() if theta_c is None else theta_c
                theta = theta_c
                source = (f"the physically consistent estimate ({exc}): its base parameters "
                          "differ from the least-squares ones within the fit")
            except IdentificationError as exc2:
                source += f" (not a rigid body; the consistent estimate failed: {exc2})"
    # a value whose torques are below 1e-10 of the measured ones is rounding
    column_rms = np.sqrt(np.mean(reg.W ** 2, axis=(0, 1)))
    negligible = 1e-10 * np.sqrt(np.mean(y ** 2)) / np.maximum(column_rms, 1e-300)
    theta, _ = dissipative_friction(bp.B, theta, reg.names, reg.n_inertial, negligible)
    result = IdentificationResult(robot.name, log.actuated, bp, est, e_ols, e_wls,
                                  bp.values(theta0), theta, theta_c, note, cond, log, reg, bodies)
    result.validation["standard_parameters"] = source
    result.validation["inconsistent_bodies"] = consistency_problems(theta[:10 * nb], bodies)
    if validate is not None:
        vlog = validate if isinstance(validate, Log) else read_log(robot, validate, **opts)
        if set(vlog.actuated) != set(log.actuated):
            raise IdentificationError(f"the validation log {vlog.source} measures "
                                      f"{list(vlog.actuated)}, the log {list(log.actuated)}: "
                                      "both must measure the same motors")
        vreg = regressor(robot, vlog.motion, log.actuated)
        tau_v = vlog.tau[:, [vlog.actuated.index(j) for j in log.actuated]]
        result.validation.update(source=vlog.source, **prediction_error(result, vreg, tau_v))
        result.validation_log = (vlog, vreg, tau_v)
    return result
