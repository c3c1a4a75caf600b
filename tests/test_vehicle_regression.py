"""Regression pins: both vehicle models' outputs on a short batch, recorded before their time loops
were merged into the one RK4 driver (:func:`bayesval.vehicles.integration.make_rk4`) and Table 5.1
was given one source. A change to either model's numbers (physics, integrator, stage grid,
parameters) fails here and must be deliberate: record the new values and say why.

The tolerance is not zero because the reference model's right-hand side is compiled with fast-math
flags, and a freshly compiled kernel and one loaded from numba's on-disk cache differ in the last
bits (observed: ~1e-14 of each series' range); the models' own discretisation error is ~1e-6.
"""

from __future__ import annotations

import numpy as np
import pytest

from bayesval.manoeuvres import NinetyDegreeTurn
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.reference import ReferenceModel
from bayesval.vehicles.single_track import simulate_abstract, static_axle_loads

TURN = NinetyDegreeTurn()
#: grid points of the pinned values: t = 3, 5, 9, 14, 17 s at dt = 0.01 s
IDX = [300, 500, 900, 1400, 1700]
RTOL = 1e-9

#: reference: payload fractions 0, 0.5, 1 with mu_road 0.8, 0.6, 0.9
REFERENCE = {
    "yaw_rate1": [
        [0.039087802775075786, 0.15221261986050108, 0.15366268437656008,
         0.07150775438039542, 0.00036198713891503624],
        [0.04101452787694914, 0.15388241494257887, 0.1550818207759054,
         0.07024263334557627, 0.0003471706859485243],
        [0.042411664596918364, 0.156439429985512, 0.15788966296713305,
         0.07001020173342459, 0.00034101111756921587]],
    "ay2": [
        [0.12605124427942604, 1.036172004639742, 1.2657969666109703, 0.9474487154461053, 0.04600656280854873],
        [0.12812398781361312, 1.0416700687671783, 1.2783993014450248,
         0.965869567562714, 0.044858684768432903],
        [0.12820641576661862, 1.0644657147340078, 1.30052949973959, 0.9731566965531157, 0.04595785186129615]],
    "articulation": [
        [0.009635360366135657, 0.11255152968026791, 0.1426292551673963,
         0.11291187503253729, 0.006241315718164458],
        [0.010556218055208079, 0.11620030754933951, 0.14471798623889673,
         0.11285376032776742, 0.00601814536954117],
        [0.011134872650060012, 0.11996614418696365, 0.15012079910001405,
         0.11630171079274579, 0.006109876982136788]],
    "roll2": [
        [0.00027828266880784914, 0.0012382607934516632, 0.0013810819645977191,
         0.0008083829748419589, 2.9194027186124034e-05],
        [0.0006943687713295341, 0.004862423193144453, 0.0058191510678104515,
         0.004190899463226762, 0.0001824165100161496],
        [0.0011097620481793455, 0.00893520354509923, 0.010737963298858032,
         0.007876419612016891, 0.0003536869600852045]],
    "vx1": [
        [8.325436235654227, 8.32379436390653, 8.321989936665569, 8.323118511387053, 8.32568964219358],
        [8.326351059801064, 8.324826526025378, 8.322314219939027, 8.322775686879226, 8.32647602400182],
        [8.326689530833244, 8.325181191829815, 8.32232534044859, 8.322483292627577, 8.326768938127719]],
    "y_rear_axle": [
        [-0.0013913965170673191, 0.4474398504766752, 12.1106145014645, 47.04063368422568, 71.95269816126626],
        [-0.0010055474473431268, 0.4493706784552636, 12.198582219085758,
         47.31999686249593, 72.23827825905825],
        [-0.0007459358831925361, 0.4554204057274689, 12.403874052914363,
         47.84453879995683, 72.75280737214345]],
}
#: abstract model with Ccy11 = 10.64 (TC2), driven by that reference run
ABSTRACT_DRIVEN = {
    "yaw_rate1": [
        [0.051907966403002374, 0.1857015825514975, 0.1886670061675101,
         0.08398967458227079, 0.0007069882340135811],
        [0.056918956941873766, 0.1878044584016231, 0.19092409364723725,
         0.08002617278839932, 0.0008126455070941473],
        [0.058703096458232046, 0.18854737934180088, 0.19134323298567835,
         0.07823541755715428, 0.0007386406324543471]],
    "ay2": [
        [0.18115105503685652, 1.2688688995756028, 1.5458710977963595,
         1.1152470113400987, 0.061297343198583314],
        [0.19456548232308496, 1.2975827772256212, 1.5639318884781113, 1.1056459586870981, 0.0613230738528988],
        [0.20046205050575994, 1.3069796337699917, 1.5675138970083458,
         1.0989895527538758, 0.05921751469906098]],
    "articulation": [
        [0.013480218201572445, 0.1387167234724842, 0.17762218331027554,
         0.13830940484639037, 0.008060373208713632],
        [0.015744519560954705, 0.14333095900240778, 0.18091180742133342,
         0.13729385341084954, 0.008085333970981523],
        [0.016530428299895816, 0.14512527761331934, 0.1817547027944232,
         0.1365953332467709, 0.007772227158553175]],
    "y_rear_axle": [
        [-0.0014567460918729416, 0.6086018454970181, 14.777313520863583,
         52.88161007416364, 76.38477904620817],
        [-0.001715274435767522, 0.6432297548888515, 15.146425526852472, 53.44237278465623, 76.73289278447365],
        [-0.0016148537954296383, 0.6580911313274378, 15.27363987137839,
         53.62473252493542, 76.86501427978604]],
}
#: abstract model with static axle loads, m2 = 7030 and 19030 kg
ABSTRACT_STATIC = {
    "yaw_rate1": [
        [0.04034416457672939, 0.15317243790478766, 0.1550618376527392,
         0.07138646540985874, 0.00040575075451881345],
        [0.04065931184194302, 0.1519494480289461, 0.15642306761996577,
         0.0731846013150125, 0.0012050158030019323]],
    "ay2": [
        [0.1391324595773995, 1.0442409295819277, 1.2779550429545656, 0.9341004633525045, 0.04859644876691356],
        [0.1423325308020632, 1.0334861252178356, 1.2865539575455303,
         0.9400875902021131, 0.06696018103374425]],
    "articulation": [
        [0.010180605127930807, 0.11338285844691894, 0.14548279091285757,
         0.11475311731268616, 0.00639758594096539],
        [0.010119345327133196, 0.11018380078656113, 0.1475515391849552,
         0.11803746576825787, 0.00952899936554174]],
    "y_rear_axle": [
        [-0.001167351491973747, 0.4800412045961322, 12.315846063987202, 47.47753786755442, 72.41680010381904],
        [-0.0027676400869682503, 0.4812340266638411, 12.287962026506943,
         47.46621726454071, 72.40179481564743]],
}


def _assert_pinned(run, pinned):
    for name, values in pinned.items():
        got = run[name].values[:, IDX]
        scale = np.max(np.abs(values))
        np.testing.assert_allclose(got, values, rtol=RTOL, atol=RTOL * scale, err_msg=name)


@pytest.fixture(scope="module")
def reference_run():
    return ReferenceModel().simulate({"payload_fraction": np.array([0.0, 0.5, 1.0]),
                                      "mu_road": np.array([0.8, 0.6, 0.9])}, TURN, dt=0.01)


def test_reference_model_outputs_are_pinned(reference_run):
    _assert_pinned(reference_run, REFERENCE)
    assert np.isnan(reference_run["wheel_lift_time"].values).all()
    np.testing.assert_allclose(reference_run["ccy_11"].values,
                               [5.320000000000001, 5.156673844646472, 4.98651321109489], rtol=1e-12)


def test_abstract_model_driven_by_the_reference_is_pinned(reference_run):
    run = simulate_abstract(AbstractParams(Ccy11=10.64), TURN, inputs=DriveInputs.from_run(reference_run))
    _assert_pinned(run, ABSTRACT_DRIVEN)


def test_abstract_model_with_static_loads_is_pinned():
    run = simulate_abstract(AbstractParams(), TURN, per_sample={"m2": np.array([7030.0, 19030.0])})
    _assert_pinned(run, ABSTRACT_STATIC)


def test_failure_times_and_reasons_are_pinned():
    ref = ReferenceModel().simulate({"payload_fraction": np.array([0.5, 1.0]),
                                     "payload_cog_height": np.array([2.0, 40.0])}, TURN)
    assert ref["failure_reason"].values.tolist() == [
        "", "rolled over: |roll angle| exceeded roll_limit at t = 8.25 s"]
    assert np.isnan(ref["wheel_lift_time"].values[0]) and ref["wheel_lift_time"].values[1] == 5.5
    assert int(np.isnan(ref["yaw_rate1"].values[1]).sum()) == 876  # NaN from the failed step on

    p = AbstractParams()
    t = TURN.time_grid(0.01)
    vx = np.full((2, t.size), TURN.speed)
    vx[1] = 0.02
    fz = np.repeat(static_axle_loads(p)[:, :, None], t.size, 2).repeat(2, axis=0)
    run = simulate_abstract(p, TURN, inputs=DriveInputs(t=t, vx=vx, fz=fz, m_add=np.zeros((2, 2))))
    assert run["failure_reason"].values.tolist() == [
        "", "articulation angle exceeded 90 deg (jackknife) at t = 2.04 s"]
    assert int(np.isnan(run["yaw_rate1"].values[1]).sum()) == 1497
