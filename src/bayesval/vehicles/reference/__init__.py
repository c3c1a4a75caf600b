"""The open reference ("implementation") model: a two-track tractor-semitrailer with roll.

Our open stand-in for the thesis's proprietary high-order model (§4.1, §4.2, §5.2.1); the equations,
degrees of freedom, parameters and limits are written out in ``docs/reference-model.md``.

Degrees of freedom per sample (22 states): ground position X, Y of the tractor reference point O1
and tractor heading psi1 [m, m, rad]; articulation theta = psi1 − psi2 [rad]; tractor longitudinal and
lateral speed u1, v1 [m/s] and yaw rate r1 [rad/s] in the tractor frame; semitrailer yaw rate r2
[rad/s]; roll angles phi1, phi2 [rad] and roll rates of the two sprung masses [rad/s]; and one lagged
lateral slip tan(alpha) [-] per wheel position (5 axles × left/right, first-order relaxation).

Physics, per unit i (Newton–Euler in the unit frame about its reference point O_i, the zero-payload
CoG of Table 5.1; sprung mass rolling about a horizontal roll axis)::

    m (u' − v r − c r²)            = ΣFx
    m (v' + u r + c r') − S phi''   = ΣFy
    I_O r' + m c (v' + u r) − P phi'' = ΣMz
    J phi'' − S (v' + u r) − P r'  = S g phi − Σk phi − Σc phi' ∓ M5

with c the laden CoG offset, S = Σ m_s h_s and P = Σ m_s x_s h_s the first moments of the sprung
masses about the roll axis, J their roll inertia about the roll axis and M5 the fifth-wheel roll
coupling moment. The fifth wheel is a holonomic joint: the hitch velocity (including the roll-induced
lateral motion of the hitch above the roll axes) is the same for both units; its force enters as a
Lagrange multiplier (Kane's method), eliminated per step through a 2×2 Schur complement. Tyre forces:
Magic Formula per wheel position (dual tyres share the side load), load-dependent via lateral load
transfer ΔFz = (k phi + c phi' + Fy h_rc)/track per axle, rolling resistance on every wheel,
aerodynamic drag, and a P speed controller: drive force K · m_total · (v_ref − u1) on the drive axle.

Integration: the shared fixed-step classical RK4 (:func:`bayesval.vehicles.integration.make_rk4`),
compiled with numba and parallel over samples (``prange``). A closed-loop manoeuvre
(:class:`bayesval.manoeuvres.PathFollowing`) runs a second RK4 loop,
:func:`~bayesval.vehicles.reference.kernel.simulate_closed_loop_nb`, in which a path-following driver
(:func:`~bayesval.vehicles.reference.kernel.driver_nb`) sets δ from the state at every stage, its
integral part one more state; open-loop runs keep their own loop.

Modules: :mod:`~bayesval.vehicles.reference.layout` (indices of the state, the per-sample parameter
row and the outputs), :mod:`~bayesval.vehicles.reference.kernel` (compiled right-hand side and batch
integration), :mod:`~bayesval.vehicles.reference.packing` (parameter rows from
:class:`~bayesval.vehicles.reference_params.ReferenceParams` and the samples) and
:mod:`~bayesval.vehicles.reference.model` (:class:`ReferenceModel`).
"""

from bayesval.vehicles.reference.kernel import rhs_nb, rhs_work_nb, simulate_batch_nb, simulate_closed_loop_nb
from bayesval.vehicles.reference.layout import (
    FAIL_REASONS,
    IDPH1,
    IDPH2,
    IPH1,
    IPH2,
    IPSI,
    IR1,
    IR2,
    ISLIP,
    ITH,
    IU1,
    IV1,
    IX,
    IY,
    N_OUT,
    N_STATE,
    NP,
    TIME_VARS,
)
from bayesval.vehicles.reference.model import ReferenceModel

__all__ = [
    "FAIL_REASONS", "IDPH1", "IDPH2", "IPH1", "IPH2", "IPSI", "IR1", "IR2", "ISLIP", "ITH", "IU1", "IV1",
    "IX", "IY", "N_OUT", "N_STATE", "NP", "TIME_VARS", "ReferenceModel", "rhs_nb", "rhs_work_nb",
    "simulate_batch_nb", "simulate_closed_loop_nb",
]
