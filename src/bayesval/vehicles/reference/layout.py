"""Index layout of the reference model's compiled kernel: state vector, per-sample parameter row,
time-series outputs and failure codes (see :mod:`bayesval.vehicles.reference`)."""

from __future__ import annotations

from bayesval.vehicles.integration import NONFINITE
from bayesval.vehicles.outputs import OPTIONAL_VARIABLES

N_STATE = 22
# state indices
IX, IY, IPSI, ITH, IU1, IV1, IR1, IR2, IPH1, IPH2, IDPH1, IDPH2, ISLIP = range(13)

# per-sample parameter layout: two unit blocks, five axle blocks, one global block
NU = 33          # unit block: 0..15 inverse mass matrix (u, v, r, phi'), then scalars, then
U_M, U_C, U_S, U_KSUM, U_CSUM, U_D = 16, 17, 18, 19, 20, 21
U_E = 22         # E = Minv A^T (4×2, row-major), A the unit's hitch-velocity Jacobian
U_K = 30         # K = A Minv A^T (k00, k01, k11)
UB = 0
NA = 10          # axle block:
A_FZ, A_KY, A_LKY, A_X, A_HALF, A_N, A_K, A_C, A_HRC, A_UNIT = range(10)
AB = 2 * NU
GB = AB + 5 * NA  # global block:
G_LMU, G_MTOT, G_LC12, G_LC21, G_K5, G_C5, G_SIGMA, G_FR, G_DRAG, G_KSPEED, G_ROLL_LIMIT = range(11)
NP = GB + 11

# time-series outputs written by the kernel, in this order
TIME_VARS: dict[str, tuple[str, str]] = {
    "steer": ("rad", "road-wheel steering angle delta"),
    "vx1": ("m/s", "tractor longitudinal speed"),
    "yaw_rate1": ("rad/s", "tractor yaw rate"),
    "yaw_rate2": ("rad/s", "semitrailer yaw rate"),
    "ay1": ("m/s^2", "tractor CoG lateral acceleration (planar, unit frame)"),
    "ay2": ("m/s^2", "semitrailer lateral acceleration at O2 (its zero-payload CoG), unit frame"),
    "articulation": ("rad", "articulation angle psi1 - psi2"),
    "x_front_axle": ("m", "tractor front-axle midpoint, ground x"),
    "y_front_axle": ("m", "tractor front-axle midpoint, ground y"),
    "x_rear_axle": ("m", "rearmost semitrailer-axle midpoint, ground x"),
    "y_rear_axle": ("m", "rearmost semitrailer-axle midpoint, ground y"),
    **{k: OPTIONAL_VARIABLES[k] for k in ("vy1", "roll1", "roll2", "ltr_steer", "ltr_drive", "ltr_tridem",
                                          "fy_11")},
}
N_OUT = len(TIME_VARS)
#: row of the steer-axle lateral force (wheel frame, sum of its two wheels) in the outputs
OUT_FY11 = list(TIME_VARS).index("fy_11")
#: what the right-hand side derives at a state (its ``aux`` argument), in this order: lateral
#: accelerations [m/s^2], Σ(Fz_right − Fz_left) per axle group [N], a wheel lifted (1) or not (0)
AUX_AY1, AUX_AY2, AUX_LTR_STEER, AUX_LTR_DRIVE, AUX_LTR_TRIDEM, AUX_LIFT = range(6)
N_AUX = 6
#: per-sample first grid points (-1: never) the kernel records: a wheel lifted (its load clamped at 0),
#: every tyre of the tractor / of the semitrailer saturated (:mod:`bayesval.vehicles.reference.validity`)
EV_WHEEL_LIFT, EV_SATURATED1, EV_SATURATED2 = range(3)
N_EVENTS = 3
ROLLED_OVER = 2  # failure code: |roll angle| beyond roll_limit
FAIL_REASONS = {NONFINITE: "non-finite state (integration diverged)",
                ROLLED_OVER: "rolled over: |roll angle| exceeded roll_limit"}


# closed-loop (path-following) runs: the integral part of the driver's steer [rad] is one more state
# after the vehicle's
I_STEER = N_STATE
N_STATE_CL = N_STATE + 1
# the driver's parameters, after the geometry (l11, lc12, lc21, l23) in the ``geo`` argument of
# :func:`bayesval.vehicles.reference.kernel.simulate_closed_loop_nb`; its ``path`` argument (4, n) holds
# the target polyline's x, y [m], tangent angle [rad] and feed-forward steer [rad] at its n vertices
D_PREVIEW_TIME, D_PREVIEW_MIN, D_KP, D_KI, D_OFFSET, D_MAX_STEER = range(4, 10)
