"""The PBS low-speed metrics (swept path width, frontal swing, tail swing, steer-tyre friction demand)
against closed forms on runs written here, and on both built-in models."""

from __future__ import annotations

import importlib.resources

import numpy as np
import pytest
import xarray as xr
from scipy.integrate import cumulative_trapezoid, solve_ivp

from bayesval.campaign import loads_study
from bayesval.campaign.config import StudyConfigError
from bayesval.errors import ParameterError
from bayesval.manoeuvres import ConstantSteer, NinetyDegreeTurn
from bayesval.metrics import LABELS, STANDARD_KEYS, UNITS, compute_metrics, missing_variables
from bayesval.metrics import PBS_LOW_SPEED_KEYS as PBS_KEYS
from bayesval.vehicles.outline import BodyOutline, unit_headings
from bayesval.vehicles.outputs import OPTIONAL_VARIABLES, make_dataset
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.reference import ReferenceModel
from bayesval.vehicles.single_track import make_rhs, simulate_abstract, static_axle_loads

V = 5.0 / 3.6                                        # PBS low-speed turn speed [m/s]
DT = 0.01
# front axle → drive axle, front axle → king pin, king pin → rearmost axle [m] (Table 5.1)
L1, C, L2 = 3.70, 3.12, 9.40
OUT = BodyOutline()
#: a ~90° left turn at 5 km/h of the 90° turn's steer profile (δ ≈ 0.31 rad held 11 s)
PBS_TURN = NinetyDegreeTurn(amplitude=0.31, t0=2.0, t1=4.0, t2=15.0, t3=17.0, duration=30.0, speed=V)


def run_of(t, psi1, psi2, front, rear, **extra) -> xr.Dataset:
    """A one-sample run of positions and headings (yaw rate from the exact ψ1 given as its derivative)."""
    data = {"x_front_axle": front[0], "y_front_axle": front[1], "x_rear_axle": rear[0],
            "y_rear_axle": rear[1], "articulation": psi1[0] - psi2, "steer": np.zeros_like(t),
            "vx1": np.full_like(t, V), **extra}
    data["yaw_rate1"] = psi1[1]
    for k in ("yaw_rate2", "ay1", "ay2"):
        data.setdefault(k, np.zeros_like(t))
    return make_dataset(t, {k: np.asarray(v, float)[None, :] for k, v in data.items()}, model="synthetic")


def mirrored(run: xr.Dataset) -> xr.Dataset:
    out = run.copy()
    for k in ("y_front_axle", "y_rear_axle", "yaw_rate1", "yaw_rate2", "articulation", "steer", "ay1", "ay2"):
        out[k] = -run[k]
    if "fy_11" in run:
        out["fy_11"] = -run["fy_11"]
    return out


# ------------------------------------------------------------------- a kinematic steady circular turn
def kinematic_turn(radius: float, straight: float = 10.0, duration: float = 160.0):
    """Front-axle midpoint straight along x for ``straight`` s, then on a left circle of ``radius`` [m]
    at V; tractor and semitrailer without tyre slip (the drive axle and the rearmost semitrailer axle
    move along their own axes), integrated to 1e-12. Returns the run and the circle's centre."""
    t = np.round(np.arange(0.0, duration + DT / 2, DT), 10)

    def front(tt):
        a = np.maximum(tt - straight, 0.0) * V / radius
        x = np.where(tt < straight, V * tt, V * straight + radius * np.sin(a))
        y = np.where(tt < straight, 0.0, radius * (1.0 - np.cos(a)))
        return x, y, np.where(tt < straight, 0.0, a)

    def rhs(tt, s):
        _, _, theta = front(np.array([tt]))
        p1, p2 = s
        r1 = V * np.sin(theta[0] - p1) / L1
        vk = V * np.array([np.cos(theta[0]), np.sin(theta[0])]) - C * r1 * np.array([-np.sin(p1), np.cos(p1)])
        r2 = (vk @ np.array([-np.sin(p2), np.cos(p2)])) / L2
        return [r1, r2]

    sol = solve_ivp(rhs, (0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-13, method="DOP853",
                    max_step=0.5)
    psi1, psi2 = sol.y
    r1 = np.array([rhs(tt, s)[0] for tt, s in zip(t, sol.y.T, strict=True)])
    fx, fy, _ = front(t)
    kx, ky = fx - C * np.cos(psi1), fy - C * np.sin(psi1)
    rear = (kx - L2 * np.cos(psi2), ky - L2 * np.sin(psi2))
    return run_of(t, (psi1, r1), psi2, (fx, fy), rear), (V * straight, radius)


def steady_radii(radius: float, o: BodyOutline = OUT) -> dict[str, float]:
    """Radii about the centre of a steady kinematic turn (tractor frame at the front axle: the centre
    at (−L1, R1); the semitrailer's rear axle on the centre's radius)."""
    r1 = np.sqrt(radius**2 - L1**2)
    rk = np.hypot(L1 - C, r1)
    rr = np.sqrt(rk**2 - L2**2)
    return {"corner": np.hypot(L1 + o.front_overhang, r1 + o.tractor_width / 2),
            "wheel": np.hypot(L1, r1 + o.steer_track / 2), "inner": rr - o.semitrailer_width / 2}


@pytest.fixture(scope="module")
def circle():
    return kinematic_turn(25.0)


def test_steady_turn_gives_the_geometric_swept_path_and_frontal_swing(circle):
    run, _ = circle
    m = compute_metrics(run, PBS_TURN, keys=["swept_path_width", "frontal_swing", "tail_swing"])
    r = steady_radii(25.0)
    assert m["swept_path_width"].values[0] == pytest.approx(r["corner"] - r["inner"], abs=2e-5)
    assert m["frontal_swing"].values[0] == pytest.approx(r["corner"] - r["wheel"], abs=2e-5)
    # no rear overhang: the rear corner never leaves its initial line (kinematic axle, no side slip)
    bare = compute_metrics(run, PBS_TURN, keys=["tail_swing"], outline=OUT.with_overrides(rear_overhang=0.0))
    assert 0.0 <= bare["tail_swing"].values[0] < 1e-9


def test_a_wider_outline_widens_the_band_by_the_geometry(circle):
    run, _ = circle
    wide = OUT.with_overrides(front_overhang=2.0, tractor_width=2.60, semitrailer_width=2.60,
                              steer_track=2.44)
    m = compute_metrics(run, PBS_TURN, keys=["swept_path_width", "frontal_swing"], outline=wide)
    r = steady_radii(25.0, wide)
    assert m["swept_path_width"].values[0] == pytest.approx(r["corner"] - r["inner"], abs=2e-5)
    assert m["frontal_swing"].values[0] == pytest.approx(r["corner"] - r["wheel"], abs=2e-5)


def test_straight_running_gives_the_widths():
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    x = V * t
    run = run_of(t, (np.zeros_like(t), np.zeros_like(t)), np.zeros_like(t), (x, 0 * t), (x - C - L2, 0 * t))
    m = compute_metrics(run, PBS_TURN, keys=["swept_path_width", "frontal_swing", "tail_swing"])
    assert m["swept_path_width"].values[0] == pytest.approx(OUT.tractor_width / 2 + OUT.semitrailer_width / 2,
                                                            rel=1e-12)
    assert m["frontal_swing"].values[0] == pytest.approx((OUT.tractor_width - OUT.steer_track) / 2, rel=1e-12)
    assert m["tail_swing"].values[0] == 0.0


# ----------------------------------------------------------------------------- tail swing, pivoting
def pivot_run(r_rear: float, yaw_rate: float = 0.1, duration: float = 12.0) -> xr.Dataset:
    """The whole (unarticulated) combination turning left about a fixed centre on the line of its
    rearmost semitrailer axle, ``r_rear`` [m] left of the axle's midpoint, from t = 0."""
    t = np.arange(0.0, duration + DT / 2, DT)
    psi = yaw_rate * t
    rear = (r_rear * np.sin(psi), r_rear - r_rear * np.cos(psi))
    front = (rear[0] + (C + L2) * np.cos(psi), rear[1] + (C + L2) * np.sin(psi))
    return run_of(t, (psi, np.full_like(t, yaw_rate)), psi, front, rear)


@pytest.mark.parametrize("r_rear", [4.0, 8.0])
@pytest.mark.parametrize("overhang", [0.0, 1.5, 2.6, 3.5])
def test_tail_swing_about_a_fixed_centre_is_the_geometric_value(r_rear, overhang):
    o = OUT.with_overrides(rear_overhang=overhang)
    rw = r_rear + o.semitrailer_width / 2      # radius of the outer side at the axle
    want = np.hypot(rw, overhang) - rw         # reached at atan(overhang / rw) < 1.2 rad of rotation
    got = compute_metrics(pivot_run(r_rear), PBS_TURN, keys=["tail_swing"], outline=o)["tail_swing"].values[0]
    # the grid samples the angle every 0.001 rad: the peak is flat there to (r · 0.0005)²/2
    assert got == pytest.approx(want, abs=1e-6)
    if overhang == 0.0:
        assert got == 0.0


# ------------------------------------------------------------------------------ friction, mirror, keys
def test_friction_demand_is_the_imposed_peak_ratio():
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    fz = 60e3 + 5e3 * np.sin(t)
    mu = 0.37 * np.sin(np.pi * t / 10.0) ** 2 * np.where(t > 5, -1.0, 1.0)  # peak 0.37, both signs
    run = run_of(t, (np.zeros_like(t), np.zeros_like(t)), np.zeros_like(t), (V * t, 0 * t),
                 (V * t - 12.0, 0 * t), fy_11=mu * fz, fz_11=fz)
    got = compute_metrics(run, PBS_TURN, keys=["steer_tyre_friction_demand"])
    assert got["steer_tyre_friction_demand"].values[0] == pytest.approx(np.max(np.abs(mu)), rel=1e-12)
    assert list(got.data_vars) == ["steer_tyre_friction_demand"]
    without = compute_metrics(run.drop_vars("fy_11"), PBS_TURN, keys=["steer_tyre_friction_demand"])
    assert np.isnan(without["steer_tyre_friction_demand"].values[0])


def test_a_right_turn_gives_the_same_values(circle):
    run, _ = circle
    t = run.time.values
    run = run.assign(fy_11=(("sample", "time"), 3e3 * np.sin(t)[None, :]),
                     fz_11=(("sample", "time"), np.full((1, t.size), 5e4)))
    left = compute_metrics(run, PBS_TURN, keys=list(PBS_KEYS))
    right = compute_metrics(mirrored(run), PBS_TURN, keys=list(PBS_KEYS))
    for k in PBS_KEYS:
        assert right[k].values[0] == pytest.approx(left[k].values[0], rel=1e-9, abs=1e-12), k


def test_only_the_asked_metrics_are_computed_and_they_are_listed():
    assert set(PBS_KEYS) <= set(STANDARD_KEYS)
    for k in PBS_KEYS:
        assert k in UNITS and k in LABELS
    assert "fy_11" in OPTIONAL_VARIABLES and OPTIONAL_VARIABLES["fy_11"][0] == "N"
    run = pivot_run(6.0)
    assert list(compute_metrics(run, PBS_TURN, keys=["tail_swing"]).data_vars) == ["tail_swing"]
    assert set(PBS_KEYS) <= set(compute_metrics(run, PBS_TURN).data_vars)
    assert missing_variables(["TC/steer_tyre_friction_demand", "tail_swing"], ["x_front_axle"]) == {
        "TC/steer_tyre_friction_demand": ("fy_11",)}


def test_outline_parameters_are_checked():
    with pytest.raises(ParameterError, match="steer_track"):
        BodyOutline(steer_track=2.6)
    with pytest.raises(ParameterError, match="front_overhang"):
        BodyOutline(front_overhang=-0.1)
    with pytest.raises(ParameterError, match="tractor_width"):
        BodyOutline(tractor_width=float("nan"))


# ----------------------------------------------------------------------------------------- studies
BASE = importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()


def test_a_study_sets_the_outline_and_bad_values_name_their_key():
    study = loads_study(BASE + "\n[outline]\nfront_overhang = 1.5\nsemitrailer_width = 2.6\n")
    assert study.outline == BodyOutline(front_overhang=1.5, semitrailer_width=2.6)
    assert loads_study(BASE).outline == BodyOutline()
    with pytest.raises(StudyConfigError, match=r"outline\.rear_overhang = -1.*line \d+"):
        loads_study(BASE + "\n[outline]\nrear_overhang = -1.0\n", source="study.toml")
    with pytest.raises(StudyConfigError, match=r"outline\.overhang .*unknown parameter"):
        loads_study(BASE + "\n[outline]\noverhang = 1.0\n", source="study.toml")


def test_friction_demand_of_recorded_runs_without_the_lateral_force_is_an_error(tmp_path):
    from bayesval.campaign.recorded_export import TRUCKSIM_STYLE, channels_toml

    ref = '[reference]\nmodel = "recorded"\nindex = "runs/index.csv"\n' + channels_toml(TRUCKSIM_STYLE)
    text = BASE.replace('[reference]\nmodel = "builtin"\n\n[reference.params]\n', ref).replace(
        "[metrics]\n", "[metrics]\nsteer_tyre_friction_demand = { epsilon = 0.1 }\n")
    with pytest.raises(StudyConfigError, match=r"metrics\.steer_tyre_friction_demand .*needs the run "
                                               r"variable\(s\) \['fy_11'\].*no channel to 'fy_11'"):
        loads_study(text, source="study.toml", base_dir=tmp_path)


# ------------------------------------------------------------------------------- the built-in models
def test_heading_integration_matches_the_single_track_models_yaw_angle():
    """ψ1 from the cumulative Simpson rule on the 0.01 s grid against an adaptive integration of the
    model's own ψ1 state: 1.3e-8 rad in the 90° turn at 5 km/h (the trapezoid: 8e-7 rad)."""
    params = AbstractParams()
    for man in (PBS_TURN, ConstantSteer()):
        run = simulate_abstract(params, man)
        t = run.time.values
        sol = solve_ivp(make_rhs(params, man), (0, t[-1]), np.zeros(7), t_eval=t, rtol=1e-12, atol=1e-12,
                        method="DOP853")
        psi1, psi2 = unit_headings(t, run.yaw_rate1.values, run.articulation.values)
        assert np.max(np.abs(psi1[0] - sol.y[2])) < 5e-8
        assert np.max(np.abs(psi2[0] - (sol.y[2] - sol.y[5]))) < 5e-8
        trapezoid = cumulative_trapezoid(run.yaw_rate1.values[0], t, initial=0.0)
        assert np.max(np.abs(psi1[0] - sol.y[2])) < 0.1 * np.max(np.abs(trapezoid - sol.y[2]))


@pytest.fixture(scope="module")
def abstract_turn():
    return simulate_abstract(AbstractParams(), PBS_TURN)


def test_both_models_give_finite_pbs_metrics_in_the_low_speed_turn(abstract_turn):
    ref = ReferenceModel().simulate({"payload_fraction": np.array([0.0, 1.0])}, PBS_TURN)
    psi1, _ = unit_headings(abstract_turn.time.values, abstract_turn.yaw_rate1.values,
                            abstract_turn.articulation.values)
    assert np.degrees(psi1[0, -1]) == pytest.approx(90.0, abs=3.0)
    for run in (abstract_turn, ref):
        m = compute_metrics(run, PBS_TURN, keys=list(PBS_KEYS))
        for k in PBS_KEYS:
            v = m[k].values
            assert np.all(np.isfinite(v)) and np.all(v >= 0), (run.attrs["model"], k, v)
        w = OUT.tractor_width / 2 + OUT.semitrailer_width / 2
        assert np.all(m["swept_path_width"].values > w)          # wider than driving straight
        assert np.all(m["frontal_swing"].values > (OUT.tractor_width - OUT.steer_track) / 2)
        assert np.all(m["steer_tyre_friction_demand"].values < 1.0)


def test_the_abstract_models_steer_force_is_its_linear_tyre(abstract_turn):
    """F_y,11 = −Ccy11 · F_z,11 · ((vy1 + l11 r1)/vx1 − δ), with vy1 + l11 r1 the lateral speed of the
    front-axle midpoint in the tractor frame, differentiated here from its path."""
    run, p = abstract_turn, AbstractParams()
    t = run.time.values
    psi1, _ = unit_headings(t, run.yaw_rate1.values, run.articulation.values)
    def speed(x):  # fourth-order central differences
        return (x[:-4] - 8.0 * x[1:-3] + 8.0 * x[3:-1] - x[4:]) / (12.0 * (t[1] - t[0]))

    vx, vy = speed(run.x_front_axle.values[0]), speed(run.y_front_axle.values[0])
    inner = slice(2, -2)
    v_lat = -np.sin(psi1[0, inner]) * vx + np.cos(psi1[0, inner]) * vy
    fz11 = static_axle_loads(p)[0, 0]
    want = -p.Ccy11 * fz11 * (v_lat / run.vx1.values[0, inner] - run.steer.values[0, inner])
    got = run.fy_11.values[0, inner]
    assert np.all(run.fz_11.values[0] == fz11)
    # 5e-5 where the stencil spans the steer profile's jumps of d²δ/dt² (t0 … t3), 2e-6 elsewhere
    assert np.max(np.abs(got - want)) < 1e-4 * np.max(np.abs(got))
    assert np.median(np.abs(got - want)) < 1e-6 * np.max(np.abs(got))
    assert np.max(np.abs(got)) > 1e3


def test_bayesval_metrics_lists_the_pbs_metrics_and_takes_an_outline(tmp_path):
    import json

    from typer.testing import CliRunner

    from bayesval.cli import app
    from bayesval.vehicles.csvio import write_run_csv

    path = tmp_path / "run.csv"
    write_run_csv(simulate_abstract(AbstractParams(), PBS_TURN), path, PBS_TURN)
    runner = CliRunner()
    res = runner.invoke(app, ["metrics", str(path), "--json", str(tmp_path / "m.json")])
    assert res.exit_code == 0, res.output
    values = json.loads((tmp_path / "m.json").read_text())
    assert set(PBS_KEYS) <= set(values) and np.isfinite(values["steer_tyre_friction_demand"])
    res = runner.invoke(app, ["metrics", str(path), "--outline", "front_overhang=2.5", "--json",
                              str(tmp_path / "m2.json")])
    assert res.exit_code == 0, res.output
    longer = json.loads((tmp_path / "m2.json").read_text())
    assert longer["frontal_swing"] > values["frontal_swing"]
    assert longer["tail_swing"] == values["tail_swing"]
    res = runner.invoke(app, ["metrics", str(path), "--outline", "nose=1"])
    assert res.exit_code != 0 and "nose" in res.output and "--outline" in res.output


def test_the_swept_path_on_sampled_times_is_the_one_on_every_time():
    """The side is taken at the times between which none of its points moves more than 0.1 m; against
    every time step of the reference's closed-loop PBS turn (all 220 000 side points of a run) the
    width differs by less than a millimetre."""
    from bayesval.manoeuvres import make_manoeuvre
    from bayesval.metrics import max_path_distance, swept_path_width
    from bayesval.vehicles.outline import outline_paths

    man = make_manoeuvre("pbs-low-speed-turn")
    run = ReferenceModel().simulate({"payload_fraction": np.array([0.0, 1.0])}, man, 0.01)
    names = ("yaw_rate1", "articulation", "x_front_axle", "y_front_axle", "x_rear_axle", "y_rear_axle")
    p = outline_paths(run["time"].values, {k: run[k].values for k in names}, BodyOutline())
    c2, s2 = np.cos(p.psi2)[:, :, None], np.sin(p.psi2)[:, :, None]
    qx = (p.inner_base_x[:, :, None] + p.side_s[:, None, :] * c2).reshape(2, -1)
    qy = (p.inner_base_y[:, :, None] + p.side_s[:, None, :] * s2).reshape(2, -1)
    reach = 2.0 * np.max(np.hypot(qx[:, :61] - p.front_x[:, :1], qy[:, :61] - p.front_y[:, :1]), axis=-1)
    every = max_path_distance(p.front_x, p.front_y, qx, qy, p.e1_start * reach[:, None])
    got = swept_path_width(p)
    assert np.all(np.abs(got - every) < 1e-3) and np.all(got <= every + 1e-12)
    assert 5.5 < got.min() and got.max() < 6.5
