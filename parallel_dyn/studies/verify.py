"""Independent verification: replay inverse-dynamics torques open loop in two engines.

The paper (section 6, Fig 10) fed its redundant-mode torques to an Adams model and
saw the end effector follow the plan within 0.4 mm (x) and 0.9 mm (y). Here the
torques of any distribution mode are replayed, from the planned initial state and
with no feedback, in

- our simulator (:mod:`parallel_dyn.simulation.engine`: RK4 + projection on the loops), and
- MuJoCo (:mod:`parallel_dyn.simulation.mujoco_engine`: the exported MJCF, stiff soft
  constraints, its own mass matrix and integrator),

and the simulated end-effector path is compared with the plan, and the two engines
with each other. Separately, at sample states of the planned motion, MuJoCo's mass
matrix and bias forces (``mj_fullM``, ``qfrc_bias``), projected on the null space of
MuJoCo's own loop-constraint Jacobian, must be balanced by our actuator torques:
``G_mj^T (M_mj a + h_mj - S^T tau) = 0``.

Targets (:class:`VerificationTargets`, defaults in :mod:`parallel_dyn.tolerances`):
end-effector error at most 1e-6 m (or rad) against the plan, loop residual at most
1e-9 m, MuJoCo within 1e-6 m of our simulator, and the projected-dynamics residual at
most 1e-6 relative. Nothing here knows the paper: its Adams comparison and Fig 10
naming live in :mod:`parallel_dyn.studies.paper`, which passes them in.

Output contract of :func:`write_verification`:

- ``tracking.csv``: ``t`` [s], ``x_plan, y_plan`` (one column per task coordinate),
  then per engine ``<c>_<engine>``, ``e<c>_<engine>`` (simulated minus planned) and
  ``loop_<engine>`` (max |phi|) [m, rad];
- ``verify.json``: per mode and engine the maximum errors per coordinate, the
  maximum loop residual, the agreement between engines, the MuJoCo-vs-inverse-
  dynamics residuals, the settings and the targets with pass/fail;
- ``tracking.png``: planned vs simulated coordinates, errors, loop residual (the
  paper study names it ``fig10_tracking.png`` and adds the paper's Adams errors).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dynamics.pipeline import InverseDynamicsResult, inverse_dynamics
from ..errors import ParallelDynError
from ..kinematics.solvers import KinematicTrajectory, track
from ..model.robot import ParallelRobot
from ..report.tables import write_csv, write_json
from ..simulation.simulate import simulate
from ..simulation.torques import TorqueTable
from ..trajectories.base import TaskTrajectory
from ..tolerances import (EE_ERROR_TARGET, ENGINE_AGREEMENT_TARGET, ID_AGREEMENT_TARGET,
                          LOOP_RESIDUAL_TARGET, MUJOCO_LOOP_RESIDUAL_TARGET)
from ..units import M_TO_MM, milli_unit, si_unit, to_milli
from ..simulation.mujoco_engine import MUJOCO_DT, mujoco_closed_loop_terms, MujocoSimulator
from .step_refinement import HALVINGS, refine_step, torque_interpolation_error
from ..dynamics.distribution import OBJECTIVES
from ..validation import require_callable, require_robot, require_trajectory, string_tuple
from ..report.plots import MODE_LABELS, pyplot, save


@dataclass(frozen=True)
class VerificationTargets:
    """What a replay must achieve, per engine where the engines differ.

    Attributes:
        ee_error: end-effector error against the plan [m for positions, rad for rotations];
        loop_residual: max loop residual of a replay in our simulator [m, rad];
        mujoco_loop_residual: the same in MuJoCo, whose soft loop constraints have their
            own floor (:data:`~parallel_dyn.tolerances.MUJOCO_LOOP_RESIDUAL_TARGET`);
        engine_agreement: max distance between the two engines' replays [m or rad];
        id_agreement: relative residual of MuJoCo's projected dynamics [-].
    """

    ee_error: float = EE_ERROR_TARGET
    loop_residual: float = LOOP_RESIDUAL_TARGET
    engine_agreement: float = ENGINE_AGREEMENT_TARGET
    id_agreement: float = ID_AGREEMENT_TARGET
    mujoco_loop_residual: float = MUJOCO_LOOP_RESIDUAL_TARGET

    def loop_target(self, engine: str) -> tuple[float, str]:
        """(loop residual target [m, rad], the verify option that sets it) of an engine."""
        if engine == "mujoco":
            return self.mujoco_loop_residual, "--mujoco-loop-tolerance"
        return self.loop_residual, "--loop-tolerance"

    def __post_init__(self) -> None:
        for name in ("ee_error", "loop_residual", "engine_agreement", "id_agreement",
                     "mujoco_loop_residual"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and value < float("inf")):
                raise ParallelDynError(f"verification target {name} must be a positive finite "
                                       f"number, got {value!r}")

    def as_dict(self) -> dict:
        """verify.json's ``targets`` entry (units in the keys)."""
        return {"ee_error_m_or_rad": self.ee_error, "loop_residual": self.loop_residual,
                "mujoco_loop_residual": self.mujoco_loop_residual,
                "mujoco_vs_pinocchio_m_or_rad": self.engine_agreement,
                "mujoco_id_relative": self.id_agreement}


@dataclass
class ModeVerification:
    """The replay of one distribution mode.

    Attributes:
        objective: distribution objective; inverse: the inverse-dynamics result whose
        torques were replayed; runs: {engine: SimulationResult}; id_check: MuJoCo's
        projected dynamics against our torques (see :func:`mujoco_id_agreement`).
    """

    objective: str
    inverse: InverseDynamicsResult
    runs: dict = field(default_factory=dict)
    id_check: dict | None = None
    targets: VerificationTargets = field(default_factory=VerificationTargets)
    #: {engine: attempts of :func:`~parallel_dyn.studies.step_refinement.refine_step`}
    refinement: dict = field(default_factory=dict)
    #: the torque table's estimated interpolation error, relative to the peak torque
    #: (:func:`~parallel_dyn.studies.step_refinement.torque_interpolation_error`)
    torque_interpolation: float = float("nan")

    @property
    def plan(self) -> np.ndarray:
        """Planned task coordinates at the torque samples, shape (n, n_task)."""
        return self.inverse.motion.x

    def error(self, engine: str) -> np.ndarray:
        """Simulated minus planned task coordinates, shape (n, n_task) [m, rad]."""
        return self.runs[engine].x - self.plan

    def summary(self, coordinates) -> dict:
        """The verify.json entry of this mode."""
        tg = self.targets
        out = {"actuation_set": self.inverse.actuation,
               "actuated_joints": list(self.inverse.actuated), "engines": {},
               "torque_interpolation_relative": self.torque_interpolation}
        for engine, run in self.runs.items():
            err = np.abs(self.error(engine)).max(axis=0)
            out["engines"][engine] = {
                "max_error": dict(zip(coordinates, map(float, err))),
                **{f"max_error_{u}": v for u, v in to_milli(coordinates, err).items()},
                "max_loop_residual": run.max_loop_residual,
                "steps": run.steps, "dt_s": run.dt, "us_per_step": run.us_per_step,
                "settings": run.settings,
                "meets_ee_target": bool(err.max() <= tg.ee_error),
                "loop_target": tg.loop_target(engine)[0],
                "meets_loop_target": bool(run.max_loop_residual <= tg.loop_target(engine)[0]),
                "step_refinement": self.refinement.get(engine, []),
            }
        if "pinocchio" in self.runs and "mujoco" in self.runs:
            d = np.abs(self.runs["mujoco"].x - self.runs["pinocchio"].x).max(axis=0)
            out["mujoco_vs_pinocchio_max"] = dict(zip(coordinates, map(float, d)))
            out.update({f"mujoco_vs_pinocchio_max_{u}": v
                        for u, v in to_milli(coordinates, d).items()})
            out["engines_agree"] = bool(d.max() <= tg.engine_agreement)
        if self.id_check is not None:
            out["mujoco_inverse_dynamics"] = self.id_check
        return out


@dataclass
class VerificationReport:
    """Every replayed mode of one robot and trajectory.

    Attributes:
        robot_name; coordinates: task coordinate names; modes: {objective: ModeVerification}.
    """

    robot_name: str
    coordinates: tuple[str, ...]
    modes: dict = field(default_factory=dict)
    targets: VerificationTargets = field(default_factory=VerificationTargets)

    def summary(self) -> dict:
        """The content of verify.json."""
        modes = {m: v.summary(self.coordinates) for m, v in self.modes.items()}
        return {
            "robot": self.robot_name,
            "what": "inverse-dynamics torques replayed open loop from the planned start state",
            "targets": self.targets.as_dict(),
            "modes": modes,
            "all_targets_met": all(_mode_ok(s) for s in modes.values()),
            "missed_targets": self.misses(modes),
            "units": "max_error*: m for x, y, z and rad for rx, ry, rz; *_mm in millimetres, "
                     "*_mrad in milliradians; loop residuals in m (rad for rotation rows)",
        }

    def misses(self, modes: dict | None = None) -> list[str]:
        """One line per missed target, naming the mode, the engine, the value and the target."""
        modes = {m: v.summary(self.coordinates) for m, v in self.modes.items()} \
            if modes is None else modes
        tg, out = self.targets, []
        for mode, s in modes.items():
            for engine, r in s["engines"].items():
                for c, e in r["max_error"].items():
                    if e > tg.ee_error:
                        out.append(f"{mode}, {engine}: end-effector error in {c} {e:.3e} "
                                   f"{si_unit(c)} > target {tg.ee_error:g} (--ee-tolerance)")
                tried = [a for a in r.get("step_refinement", ()) if "max_error" in a]
                if len(tried) > 1 and not r["meets_ee_target"]:
                    out.append(f"{mode}, {engine}: end-effector error not brought within "
                               "target by halving the step (" + ", ".join(
                                   f"{a['max_error']:.2e} at {a['dt_s']:.3g} s" for a in tried)
                               + "): what remains is not the step's; the torque table "
                               f"interpolates its samples to ~{s['torque_interpolation_relative']:.1e} "
                               "(relative), an input error the open loop grows (more samples "
                               "divide it by 16 per doubling)")
                if not r["meets_loop_target"]:
                    target, option = tg.loop_target(engine)
                    out.append(f"{mode}, {engine}: loop residual {r['max_loop_residual']:.3e} "
                               f"m (rad for rotation rows) > target {target:g} ({option})")
            if not s.get("engines_agree", True):
                c, d = max(s["mujoco_vs_pinocchio_max"].items(), key=lambda cd: cd[1])
                out.append(f"{mode}: MuJoCo and our simulator differ by {d:.3e} {si_unit(c)} "
                           f"in {c} > target {tg.engine_agreement:g} (--engine-tolerance)")
            idc = s.get("mujoco_inverse_dynamics")
            if idc is not None and not idc["meets_target"]:
                worst = max(idc["relative_residual_max"],
                            idc.get("relative_torque_difference_max", 0.0))
                out.append(f"{mode}: MuJoCo's projected dynamics disagree with our torques by "
                           f"{worst:.3e} (relative) > target {tg.id_agreement:g} (--id-tolerance)")
        return out


def _mode_ok(s: dict) -> bool:
    ok = all(e["meets_ee_target"] and e["meets_loop_target"] for e in s["engines"].values())
    ok = ok and s.get("engines_agree", True)
    idc = s.get("mujoco_inverse_dynamics")
    return ok and (idc is None or idc["meets_target"])


def torque_table(result: InverseDynamicsResult) -> TorqueTable:
    """The torques of an inverse-dynamics result as a (cubic) torque table."""
    return TorqueTable(result.t, result.tau, result.actuated, source=f"{result.objective} torques")


def replay(robot: ParallelRobot, result: InverseDynamicsResult, *,
           engines=("pinocchio", "mujoco"), dt: float | None = None,
           mujoco_dt: float | None = None, pinocchio_options: dict | None = None,
           mujoco_options: dict | None = None, id_samples: int = 7,
           targets: VerificationTargets | None = None,
           refine_steps: bool = True) -> ModeVerification:
    """Replay one result's torques open loop from its planned start state.

    Args:
        engines: which engines to run.
        dt: our largest step [s] (default: the torque sample interval, halved while a
            replay misses its targets and the halving reduces its error:
            :mod:`parallel_dyn.studies.step_refinement`).
        mujoco_dt: MuJoCo's largest step [s] (default: mujoco_engine.MUJOCO_DT, refined
            in the same way).
        pinocchio_options, mujoco_options: extra engine settings.
        id_samples: states of the motion at which MuJoCo's projected dynamics are
            checked against the torques (0: no check; needs 'mujoco' in engines).
        targets: what the replay must achieve (default: :class:`VerificationTargets`()).
        refine_steps: halve a default step while that helps (False: one replay per
            engine at its default step, as a benchmark times it).
    """
    targets = VerificationTargets() if targets is None else targets
    motion = result.motion
    mode = ModeVerification(result.objective, result, targets=targets,
                            torque_interpolation=torque_interpolation_error(
                                result.t, result.tau, result.actuated))
    table = torque_table(result)
    for engine in engines:
        options = (pinocchio_options if engine == "pinocchio" else mujoco_options) or {}
        given = dt if engine == "pinocchio" else mujoco_dt

        def run_at(step, engine=engine, options=options):
            return simulate(robot, table, q0=motion.q[0], v0=motion.v[0],
                            actuation=result.actuation, dt=step, t_out=table.t,
                            engine=engine, **options)

        def meets(run, engine=engine):
            return bool(np.abs(run.x - mode.plan).max() <= targets.ee_error and
                        run.max_loop_residual <= targets.loop_target(engine)[0])
        if given is not None:  # the user's step, as given
            mode.runs[engine] = run_at(given)
            continue
        base = float(np.diff(table.t).max()) if engine == "pinocchio" else MUJOCO_DT
        mode.runs[engine], mode.refinement[engine] = refine_step(
            run_at, base, mode.plan, meets, first=None if engine == "pinocchio" else MUJOCO_DT,
            halvings=HALVINGS if refine_steps else 0)
    if id_samples and "mujoco" in engines:
        mode.id_check = mujoco_id_agreement(robot, result, samples=id_samples,
                                            mujoco_options=mujoco_options,
                                            target=targets.id_agreement)
    return mode


def mujoco_id_agreement(robot: ParallelRobot, result: InverseDynamicsResult, *,
                        samples: int = 7, mujoco_options: dict | None = None,
                        target: float = ID_AGREEMENT_TARGET) -> dict:
    """MuJoCo's closed-loop dynamics against our torques at states of the motion.

    At each of ``samples`` states (q, v, a) evenly spread over the interior of the
    motion, with MuJoCo's own mass matrix, bias forces and loop-constraint
    Jacobian J_mj: G = basis of null(J_mj), r = G^T (M a + h), N = G^T S^T, and

    - ``relative_residual`` = |N tau - r| / max(|r|, |N| |tau|): zero when our torques
      produce the motion in MuJoCo's model (any distribution mode);
    - for a square actuation set, the torques MuJoCo's equations give,
      tau_mj = N^-1 r, against ours: ``relative_torque_difference``;
    - ``tree_terms_relative``: |(M a + h)_mj - rnea_ours| / |rnea_ours| (no loops).

    Returns:
        a dict with the maxima over the samples and ``meets_target`` (``target``, relative).
    """
    sim = MujocoSimulator(robot, actuation=result.actuation, **(mujoco_options or {}))
    motion = result.motion
    n = len(motion.t)
    ks = np.unique(np.linspace(1, max(n - 2, 1), samples).round().astype(int))
    S = robot.selection(result.actuated)
    res, dtau, tree = [], [], []
    for k in ks:
        b, _, G = mujoco_closed_loop_terms(sim, motion.q[k], motion.v[k], motion.a[k])
        r = G.T @ b
        N = G.T @ S.T
        tau = result.tau[k]
        scale = max(np.linalg.norm(r), np.linalg.norm(N, 2) * np.linalg.norm(tau), 1e-300)
        res.append(float(np.linalg.norm(N @ tau - r) / scale))
        if N.shape[0] == N.shape[1]:
            tau_mj = np.linalg.solve(N, r)
            dtau.append(float(np.linalg.norm(tau_mj - tau) / max(np.linalg.norm(tau), 1e-300)))
        b_ours = result.dynamics.b[k]
        tree.append(float(np.linalg.norm(b - b_ours) / max(np.linalg.norm(b_ours), 1e-300)))
    out = {"samples": [int(k) for k in ks],
           "t_s": [float(motion.t[k]) for k in ks],
           "relative_residual_max": max(res),
           "tree_terms_relative_max": max(tree),
           "target": target}
    if dtau:
        out["relative_torque_difference_max"] = max(dtau)
    out["meets_target"] = bool(max(res) <= target and (not dtau or max(dtau) <= target))
    return out


def verify(robot: ParallelRobot, trajectory: TaskTrajectory | KinematicTrajectory,
           objectives: Sequence[str] = ("min-force",), *,
           actuation: str | None = None, working_mode: str | None = None,
           limits: dict | None = None,
           engines: Sequence[str] = ("pinocchio", "mujoco"), dt: float | None = None,
           mujoco_dt: float | None = None, id_samples: int = 7, results: dict | None = None,
           targets: VerificationTargets | None = None,
           progress: Callable[..., object] | None = None) -> VerificationReport:
    """Inverse dynamics of a trajectory per objective, then replay in every engine.

    Args:
        trajectory: a TaskTrajectory or a tracked KinematicTrajectory.
        objectives: distribution objectives to verify.
        limits: {joint: (lower, upper)} [N*m], the distribution's bounds (default: the
            robot's limits).
        results: already computed {objective: InverseDynamicsResult} to reuse.
        targets: what every replay must achieve (default: :class:`VerificationTargets`()).
        progress: optional callable(k) after each objective, k its index in
            ``objectives`` (the library's convention: the index of the item just done).
    """
    require_robot(robot)
    require_trajectory(trajectory)
    require_callable("progress", progress)
    objectives = string_tuple("objectives", objectives)
    bad = [o for o in objectives if o not in OBJECTIVES]
    engines = string_tuple("engines", engines)
    bad_engines = [e for e in engines if e not in ("pinocchio", "mujoco")]
    if bad or bad_engines or not objectives or not engines:
        raise ParallelDynError(f"verify: unknown objective(s) {bad} or engine(s) {bad_engines}; "
                               f"valid objectives: {', '.join(OBJECTIVES)}; engines: pinocchio, "
                               "mujoco (at least one of each)")
    motion = trajectory if isinstance(trajectory, KinematicTrajectory) else \
        track(robot, trajectory, working_mode=working_mode)
    targets = VerificationTargets() if targets is None else targets
    report = VerificationReport(robot.name, tuple(robot.task.coordinates), targets=targets)
    for k, objective in enumerate(objectives):
        res = (results or {}).get(objective)
        if res is None:
            res = inverse_dynamics(robot, motion, objective, actuation=actuation, limits=limits)
        report.modes[objective] = replay(robot, res, engines=engines, dt=dt, mujoco_dt=mujoco_dt,
                                         id_samples=id_samples, targets=targets)
        if progress is not None:
            progress(k)
    return report


def tracking_table(mode: ModeVerification, coordinates) -> tuple[list[str], np.ndarray]:
    """(header, table) of tracking.csv for one mode (see the module docstring)."""
    header = ["t"] + [f"{c}_plan" for c in coordinates]
    cols = [mode.inverse.t, mode.plan]
    for engine, run in mode.runs.items():
        header += [f"{c}_{engine}" for c in coordinates]
        header += [f"e{c}_{engine}" for c in coordinates]
        header.append(f"loop_{engine}")
        cols += [run.x, mode.error(engine), run.loop_residual]
    return header, np.column_stack(cols)


def write_verification(report: VerificationReport, folder: Path, *, primary: str | None = None,
                       plot: bool = True, svg: bool = False, figure: str = "tracking.png",
                       reference: dict | None = None) -> dict:
    """Write tracking.csv (of the primary mode), verify.json and the tracking figure.

    Args:
        primary: the mode written to tracking.csv and plotted (default: min-force
            when verified, else the first); every other mode goes to
            ``tracking_<mode>.csv``.
        figure: the figure's file name.
        reference: extra error levels drawn on the figure, {coordinate: (value [m or
            rad], label)} (the paper study passes its Adams errors).
    Returns:
        verify.json's content.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if primary is None:
        primary = "min-force" if "min-force" in report.modes else next(iter(report.modes))
    for name, mode in report.modes.items():
        fname = "tracking.csv" if name == primary else f"tracking_{name}.csv"
        write_csv(folder / fname, *tracking_table(mode, report.coordinates))
    summary = report.summary()
    summary["tracking_csv_mode"] = primary
    write_json(folder / "verify.json", summary)
    if plot:
        plot_tracking(report.modes[primary], report.coordinates, folder / figure, svg=svg,
                      reference=reference)
    return summary


def plot_tracking(mode: ModeVerification, coordinates, path: Path, *, svg: bool = False,
                  reference: dict | None = None) -> None:
    """Planned vs replayed coordinates, errors and loop residual (the paper's Fig 10 layout).

    Args:
        reference: extra error levels to draw, {coordinate: (value [m or rad], label)}.
    """
    plt = pyplot()
    nc = len(coordinates)
    fig, axes = plt.subplots(3, nc, figsize=(4.6 * nc, 8.0), squeeze=False, sharex=True)
    t = mode.inverse.t
    styles = {"pinocchio": dict(ls="--", lw=1.2), "mujoco": dict(ls=":", lw=1.6)}
    for i, c in enumerate(coordinates):
        ax = axes[0][i]
        u = milli_unit(c)
        ax.plot(t, mode.plan[:, i] * M_TO_MM, color="k", lw=2.5, alpha=0.35, label="planned")
        for engine, run in mode.runs.items():
            ax.plot(t, run.x[:, i] * M_TO_MM, label=f"replayed, {engine}",
                    **styles.get(engine, {}))
        ax.set_ylabel(f"{c} [{u}]")
        ax.legend(fontsize=8)
        ax = axes[1][i]
        for engine in mode.runs:
            e = np.abs(mode.error(engine)[:, i]) * M_TO_MM
            ax.semilogy(t, np.maximum(e, 1e-16), label=engine)
        target = mode.targets.ee_error * M_TO_MM
        ax.axhline(target, color="r", lw=0.8, label=f"target {target:g} {u}")
        if reference and c in reference:
            value, label = reference[c]
            ax.axhline(value * M_TO_MM, color="gray", lw=0.8, ls="-.", label=label)
        ax.set_ylabel(f"|error {c}| [{u}]")
        ax.legend(fontsize=8)
    ax = axes[2][0]
    for engine, run in mode.runs.items():
        ax.semilogy(t, np.maximum(run.loop_residual, 1e-18), label=engine)
    for engine in mode.runs:
        target = mode.targets.loop_target(engine)[0]
        ax.axhline(target, color="r", lw=0.8, ls="-" if engine == "pinocchio" else "--",
                   label=f"target {engine} {target:g} m")
    ax.set_ylabel("loop residual max |phi| [m, rad]")
    ax.legend(fontsize=8)
    if nc > 1:
        ax = axes[2][1]
        if "pinocchio" in mode.runs and "mujoco" in mode.runs:
            d = np.abs(mode.runs["mujoco"].x - mode.runs["pinocchio"].x) * M_TO_MM
            for i, c in enumerate(coordinates):
                ax.semilogy(t, np.maximum(d[:, i], 1e-16), label=c)
            target = mode.targets.engine_agreement * M_TO_MM
            ax.axhline(target, color="r", lw=0.8, label=f"target {target:g}")
            ax.set_ylabel("|MuJoCo - ours| [mm, mrad]")
            ax.legend(fontsize=8)
        else:
            ax.set_visible(False)
        for ax in axes[2][2:]:
            ax.set_visible(False)
    for ax in axes[2]:
        ax.set_xlabel("t [s]")
    fig.subplots_adjust(wspace=0.32)
    fig.suptitle(f"open-loop replay of the {MODE_LABELS.get(mode.objective, mode.objective)} "
                 "torques", fontsize=10)
    save(fig, path, svg)
