"""Named tolerances, in one place, with what each one bounds and why.

Each is a default: the functions that use one take it as a keyword argument, and the
command line exposes the verification targets (``verify --ee-tolerance`` ...).
"""
from __future__ import annotations

import numpy as np

# -- kinematics ----------------------------------------------------------------------
#: Loop (and task) residual at which a position solve stops [m, rad]: about 1e4
#: machine epsilons of a 1 m mechanism, far below any physical meaning.
ASSEMBLY_TOL = 1e-12
#: Relative singular value below which a loop Jacobian row is dependent [-]
#: (:func:`numerical_rank`, every rank decision of the loaders).
RANK_TOL = 1e-9
#: Relative size below which an importer treats a motion as structurally absent [-].
STRUCTURAL_TOL = 1e-6
#: Two revolute axes are one line (a closure the importers reduce to a coaxial pair)
#: when their directions agree to this (1 - |cos|) [-] and both joint origins lie this
#: close to the line [m]: about the rounding of a file written to 8 or 9 digits.
COAXIAL_TOL = 1e-8
#: Damping range of the Levenberg-Marquardt position solves (kinematics.solvers, the
#: importers' cut assembly) [the squared residual's unit per squared joint unit]: after a
#: successful step the damping shrinks (/3) no lower than LM_DAMPING_MIN, so the step
#: stays Gauss-Newton's to rounding; a solve whose damping grows past LM_DAMPING_MAX has
#: stalled and stops.
LM_DAMPING_MIN = 1e-12
LM_DAMPING_MAX = 1e12
#: Type I measure (inverse condition number of [K; J_task]) above which the stack is
#: regular enough for the conditioning index of an actuation set to be computed (it is
#: reported 0 below) [-].
TYPE_I_REGULAR_MIN = 1e-12


def numerical_rank(singular_values, scale: float | None = None, *, tol: float = RANK_TOL) -> int:
    """The rank test: how many singular values exceed ``tol * scale``.

    Args:
        singular_values: shape (k,) (any order);
        scale: the reference [the matrix's unit] (default: the largest singular value);
            ``max(s_max, 1)`` makes the test absolute for a matrix of small entries;
        tol: the relative threshold [-] (:data:`RANK_TOL`; :data:`STRUCTURAL_TOL` for
            structural rows).
    """
    s = np.asarray(singular_values, dtype=float)
    if s.size == 0:
        return 0
    ref = s.max() if scale is None else scale
    return int(np.sum(s > tol * max(ref, 1e-300)))

# -- dynamics ------------------------------------------------------------------------
#: ProxSuite's absolute stopping accuracy for the distribution QPs (the dense one per
#: sample and the stacked sparse one), relative stopping off: far below QP_RESIDUAL_TOL,
#: so that a converged sample passes the residual test [-, the QP's scaled units].
QP_EPS_ABS = 1e-13
#: Relative KKT residual of a distribution QP's solution (primal: |N tau - r| and the
#: bound violation, against max(1, |tau|); dual: |H tau + g + N^T y + z|, against
#: max(1, |H tau|, |g|)) up to which a sample is 'solved'; a bound violated by more
#: makes the limits infeasible [-].
QP_RESIDUAL_TOL = 1e-9

# -- closure geometry (checked at load, parallel_dyn/model/closures) -----------------------
#: Where a closure's two frames meet at a working mode's starting configuration (origins
#: within this distance [m]; for a slider, frame B's origin this close to the rail line),
#: the mechanism is drawn assembled there, and the joint's orientation precondition must
#: hold to CLOSURE_ANGLE_TOL: about the rounding of a file written to 6 digits.
CLOSURE_MEET_TOL = 1e-6
#: Largest error of a closure's orientation precondition [rad]: a universal joint's two
#: axes orthogonal, a revolute joint's two axes parallel, a slider's or a weld's two
#: frames parallel. (A 5 degree error re-posed a test mechanism and moved its peak torques
#: by 2 to 7 percent without a word.)
CLOSURE_ANGLE_TOL = 1e-6
#: Out-of-plane offset [m] and Jacobian row norm [m/rad] below which the tree keeps a
#: planar_point closure's two frames in its plane (checked at every configuration).
PLANARITY_TOL = 1e-9

# -- working modes (importers/mode_checks.py: notes, not errors) ----------------------------
#: Type I measure (inverse condition number of [K; J_task]) below which an assembled
#: working mode is reported near a type I singularity [-].
TYPE_I_WARNING = 1e-3
#: Difference in magnitude of alike legs' joint coordinates beyond which a working mode
#: is reported as breaking the model's symmetry [rad or m] (equal to rounding when symmetric).
SYMMETRY_TOL = 1e-6

# -- trajectory files (trajectories/files.py) --------------------------------------------
#: A column of a trajectory CSV that does not move is judged on this fraction of the
#: largest column's scale (its own scale is rounding noise) when its rates are checked [-].
COLUMN_SCALE_FLOOR = 1e-9

# -- simulation ----------------------------------------------------------------------
#: Loop residual the simulator's position projection reaches after each step [m, rad]:
#: tighter than ASSEMBLY_TOL so that replays stay on the loops to rounding.
PROJECTION_TOL = 1e-14
#: Loop residual before projection beyond which a step is called divergent [m, rad].
MAX_STEP_DRIFT = 1e-6
#: Loop residual a simulation's start state may have [m, rad].
START_TOL = 1e-9
#: Relative margin within which two times, or two step lengths, of a simulation are the
#: same [-]: the ceil of span/dt that counts the steps (a span of 10 steps is not 11),
#: a torque table queried at its first or last sample, a repeated Adams-Bashforth step.
#: (The compiled simulator, src/simulator.cpp, uses the same 1e-9 for its step count.)
TIME_REL_TOL = 1e-9
#: Loop residual |phi(q)| and loop velocity |K v| / (1 + |v|) a joint motion given to
#: the control-rate API (``InverseDynamicsController.from_joints``) may have [m, rad].
JOINT_MOTION_TOL = 1e-9

# -- verification targets (issue 3) --------------------------------------------------
#: End-effector tracking error of an open-loop replay against the plan [m or rad].
EE_ERROR_TARGET = 1e-6
#: Loop residual of a replay in our simulator [m, rad] (it projects on the loops each step).
LOOP_RESIDUAL_TARGET = 1e-9
#: Loop residual of a replay in MuJoCo [m, rad]. MuJoCo's loops are soft constraints: its
#: solver drives a violation r back along the reference dynamics of ``solref`` (time
#: constant 2 steps, the stiffest its safety clamp allows), so a loop moving with
#: acceleration a stays violated by about a * timeconst^2; measured with the default
#: 1e-4 s step on the catalog's legged models: 5.8e-9 (gepetto/5bar_linkage_iso6d),
#: 2.8e-8 (gepetto/cassie_like), 1.4e-7 (gepetto/digit_like), scaling with the step
#: squared (docs/simulation.md). The engines' agreement and the end-effector targets
#: (1e-6) hold the replay itself to the same accuracy for both.
MUJOCO_LOOP_RESIDUAL_TARGET = 1e-6
#: Distance between the two engines' replays [m or rad].
ENGINE_AGREEMENT_TARGET = 1e-6
#: Relative residual of MuJoCo's projected dynamics against our torques [-].
ID_AGREEMENT_TARGET = 1e-6

# -- identification (docs/identification.md) ---------------------------------------
#: Rank tolerance of the base parameters: a diagonal entry of the column-scaled
#: regressor's pivoted QR below this times the first marks a dependent column [-].
#: The dependent columns of the catalog robots sit at 1e-13..1e-16 (Gepetto's
#: robot_delta: 1.4e-10), the independent ones above 1e-5 except Cassie's smallest,
#: 2e-9; Gepetto's disney_like has no gap (1.0e-9 against 7.8e-10): its rank is
#: uncertain (docs/identification.md's table).
BASE_RANK_TOL = 1e-9
#: A regressor column whose norm is below this times the largest column's is rounding
#: (a body that never rotates: its rotational inertia) and is dropped before the
#: columns are scaled [-].
BASE_ZERO_COLUMN_TOL = 1e-10
#: Regrouping coefficients of the scaled QR below this are rounding, set to zero [-].
BASE_COEFFICIENT_TOL = 1e-10
#: Largest condition number of a log's column-scaled (weighted) base regressor that
#: identification accepts: above it the log does not excite every base parameter [-].
EXCITATION_COND_MAX = 1e5
#: A base regressor column whose RMS over a log is below this times its RMS over the
#: random samples of the base parameters (unit rates and accelerations) is not excited
#: (a joint that does not move, a velocity that is rounding) [-].
EXCITATION_MIN_COLUMN = 1e-6
#: Speed below which a joint's Coulomb friction has no sign (a joint at rest; rounding
#: of a filtered constant) [rad/s or m/s].
COULOMB_DEADBAND = 1e-9
#: Largest deviation of a log's time steps from their mean, relative [-] (filtering
#: and differentiation need a uniform rate).
LOG_TIME_UNIFORMITY = 1e-3
#: Distance between the log's redundant actuated positions and those the kinematics
#: gives from the driving set [rad or m]: beyond it the log is not this robot's motion.
LOG_POSITION_TOL = 1e-3
