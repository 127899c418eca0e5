"""Named tolerances, in one place, with what each one bounds and why.

Each is a default: the functions that use one take it as a keyword argument, and the
command line exposes the verification targets (``verify --ee-tolerance`` ...).
"""
from __future__ import annotations

# -- kinematics ----------------------------------------------------------------------
#: Loop (and task) residual at which a position solve stops [m, rad]: about 1e4
#: machine epsilons of a 1 m mechanism, far below any physical meaning.
ASSEMBLY_TOL = 1e-12
#: Relative singular value below which a loop Jacobian row is dependent [-].
RANK_TOL = 1e-9
#: Relative size below which an importer treats a motion as structurally absent [-].
STRUCTURAL_TOL = 1e-6

# -- simulation ----------------------------------------------------------------------
#: Loop residual the simulator's position projection reaches after each step [m, rad]:
#: tighter than ASSEMBLY_TOL so that replays stay on the loops to rounding.
PROJECTION_TOL = 1e-14
#: Loop residual before projection beyond which a step is called divergent [m, rad].
MAX_STEP_DRIFT = 1e-6
#: Loop residual a simulation's start state may have [m, rad].
START_TOL = 1e-9
#: Loop residual |phi(q)| and loop velocity |K v| / (1 + |v|) a joint motion given to
#: the control-rate API (``InverseDynamicsController.from_joints``) may have [m, rad].
JOINT_MOTION_TOL = 1e-9

# -- verification targets (issue 3) --------------------------------------------------
#: End-effector tracking error of an open-loop replay against the plan [m or rad].
EE_ERROR_TARGET = 1e-6
#: Loop residual of a replay [m, rad].
LOOP_RESIDUAL_TARGET = 1e-9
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
