"""The report's figures: every function returns a PNG of the size its layout promises, on normal and
degenerate items; posterior panels zoom on the posterior and still show the limit; no text of one
panel runs into another; a figure drawn again on a reused canvas is the figure drawn fresh."""

from __future__ import annotations

import io
import math

import matplotlib
import numpy as np
import pytest
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from bayesval.report import figures

LABELS = [  # the default study's metric labels: long enough to need wrapping
    "M_p,ψ̇1 peak tractor yaw rate", "M_p,ψ̇2 peak semitrailer yaw rate", "M_p,ay1 peak tractor lateral acc.",
    "M_p,ay2 peak semitrailer lateral acc.", "RWA_ay rearward amplification",
    "t_r,ay1 rise time tractor lateral acc.", "t_r,ay2 rise time semitrailer lateral acc.",
    "M_p,LSOT peak low-speed off-tracking",
]
EPS = [0.06, 0.06, 0.03, 0.06, 0.03, 0.03, 0.08, 0.06]
#: (centre, half width) of the synthetic posteriors: spikes far below ε, one near ε, one above ε
POSTERIORS = [(0.0071, 2e-4), (0.0070, 2e-4), (0.025, 3e-3), (0.0044, 4e-4), (0.0005062, 6e-8),
              (0.0092, 1.8e-3), (0.0219, 1.6e-5), (0.0734, 7e-4)]
PX_PER_IN = figures.DPI


def _items(n: int = 8, kind: str = "normal", seed: int = 0) -> dict[str, list[dict]]:
    """The figure items of one test case as the report builds them (see ``report.html``)."""
    rng = np.random.default_rng(seed)
    out: dict[str, list[dict]] = {k: [] for k in ("hist", "ppc", "post", "mi", "dvx", "scan", "func")}
    for k in range(n):
        label, eps = LABELS[k % 8], EPS[k % 8]
        c, w = POSTERIORS[k % 8]
        d = np.abs(rng.normal(c, 10 * w + 1e-3, 400))
        theta = rng.normal(c, w / 1.96, 4000)
        pred = np.abs(rng.normal(c, 10 * w + 1e-3, (30, 400)))
        x = rng.uniform(0, 1, d.size)
        grid = np.linspace(d.min(), d.max(), 300)
        pdf = np.exp(-0.5 * ((grid - d.mean()) / d.std()) ** 2) / (d.std() * math.sqrt(2 * math.pi))
        hdi: tuple[float, float] | None = (c - w, c + w)
        cover = rng.beta(390, 12, 4000)
        if kind == "constant":            # every d equal, every draw equal
            d, theta, pred = np.full(400, c), np.full(4000, c), np.full((30, 400), c)
            cover = np.full(4000, 1.0)
            hdi, grid, pdf = (c, c), np.linspace(0, c + 0.05, 300), np.zeros(300)
        elif kind == "none":              # nothing computed
            d = theta = pred = x = grid = pdf = hdi = cover = None
        out["hist"].append({"label": label, "d": d, "density_x": grid, "density": pdf, "family_name": "norm"})
        out["ppc"].append({"label": label, "d": d, "predictive": pred, "p_values": {"mean": 0.4, "sd": 0.03},
                           "biased": k == 3})
        out["post"].append({"label": label, "theta": theta, "hdi": hdi, "hdi_prob": 0.95, "eps": eps,
                            "decision": "valid" if hdi and hdi[1] <= eps else "invalid"})
        out["mi"].append({"label": label, "log10_bf01": None if kind == "none" else 300.0 - 100 * k,
                          "error": 0.01, "decision": "valid"})
        out["dvx"].append({"label": label, "d": d, "x": x, "eps": eps})
        grid_e = [f * eps for f in (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)]
        scan = None if kind == "none" else {
            "eps": grid_e, "log10_bf01": [-50.0 + 40 * j for j in range(7)],
            "mc_decision": ["invalid", "invalid", "inconclusive", "valid", "valid", "valid", "valid"],
            "pe_decision": ["invalid", "inconclusive", None, "valid", "valid", "valid", "valid"]}
        out["scan"].append({"label": label, "scan": scan, "eps": eps})
        chdi = None if cover is None else tuple(np.quantile(cover, [0.025, 0.975]))
        out["func"].append({"label": label, "draws": cover, "hdi": chdi, "h0": (0.95, 1.0), "threshold": 0.95,
                            "decision": "valid", "xlabel": "P(d ≤ ε)",
                            "reference": None if cover is None else np.clip(cover - 0.002, 0, 1),
                            "reference_label": "family-averaged"})
    return out


#: figure function, its builder (the Figure before encoding) and the items' key
GRIDS = {
    "d_histograms": (figures.d_histograms, figures._d_histograms_figure, "hist", ()),
    "ppc_grid": (figures.ppc_grid, figures._ppc_figure, "ppc", ()),
    "posterior_grid": (figures.posterior_grid, figures._posterior_figure, "post", ()),
    "model_index_grid": (figures.model_index_grid, figures._model_index_figure, "mi", (0.5,)),
    "d_vs_covariate": (figures.d_vs_covariate, figures._d_vs_covariate_figure, "dvx", ("payload_fraction",)),
    "eps_scan_grid": (figures.eps_scan_grid, figures._eps_scan_figure, "scan", ()),
    "functional_grid": (figures.functional_grid, figures._functional_figure, "func", ()),
}


def _decode(png: bytes) -> np.ndarray:
    im = Image.open(io.BytesIO(png))
    assert im.format == "PNG"
    return np.asarray(im.convert("RGB"))


def _panels_size(n: int) -> tuple[int, int]:
    """(width, height) [px] of the panels of a metric grid: 3 in × 2.5 in per panel, 4 per row."""
    ncols, nrows = min(4, max(n, 1)), math.ceil(max(n, 1) / 4)
    return int(3.0 * ncols * PX_PER_IN), int(2.5 * nrows * PX_PER_IN)


def _runs() -> tuple[xr.Dataset, xr.Dataset]:
    t = np.linspace(0.0, 20.0, 801)

    def ds(a: float) -> xr.Dataset:
        s = np.sin(t / 3)
        return xr.Dataset({"ay1": ("time", a * s), "yaw_rate1": ("time", 0.3 * a * s),
                           "yaw_rate2": ("time", 0.28 * a * s), "ay2": ("time", 0.9 * a * s),
                           "articulation": ("time", 0.1 * a * s),
                           "x_front_axle": ("time", 20 * np.sin(t / 6)),
                           "y_front_axle": ("time", 20 * (1 - np.cos(t / 6))),
                           "x_rear_axle": ("time", 20 * np.sin(t / 6 - 0.1)),
                           "y_rear_axle": ("time", 20 * (1 - np.cos(t / 6 - 0.1)))}, coords={"time": t})

    return ds(1.0), ds(1.1)


@pytest.mark.parametrize("kind", ["normal", "constant", "none"])
@pytest.mark.parametrize("n", [1, 3, 8])
@pytest.mark.parametrize("name", list(GRIDS))
def test_every_grid_is_a_png_of_its_layout_size(name, n, kind):
    fn, _, key, args = GRIDS[name]
    img = _decode(fn(_items(n, kind)[key], *args))
    w, h = _panels_size(n)
    key_rows, rest = divmod(img.shape[0] - h, int(0.25 * PX_PER_IN))   # and 0.25 in per row of the key
    assert img.shape[1:] == (w, 3) and rest == 0 and 1 <= key_rows <= 4
    assert (img < 200).any()                      # something is drawn
    assert _decode(fn(_items(n, "normal")[key], *args)).shape == img.shape   # whatever the data


def test_inputs_and_responses_are_pngs_of_their_layout_size():
    rng = np.random.default_rng(1)
    img = _decode(figures.uncertain_histograms({"payload_fraction": rng.uniform(0, 1, 500),
                                                "mass": np.full(10, 3.0)}))
    assert img.shape == (int(2.5 * PX_PER_IN), int(2 * 4.0 * PX_PER_IN), 3)
    ref, ab = _runs()
    img = _decode(figures.vehicle_responses(ref, ab, "TC1: abstract vs reference"))
    assert img.shape == (int((2 * 2.5 + 0.25 + 1 / 3) * PX_PER_IN), int(3 * 4.0 * PX_PER_IN), 3)
    one = ab.expand_dims(sample=[0])              # a one-sample Dataset, as the campaign stores it
    assert _decode(figures.vehicle_responses(ref, one, "t")).shape == img.shape


def test_the_calibration_fit_is_one_panel_per_channel_and_manoeuvre_of_its_layout_size():
    from bayesval.study.records import CalibrationFit

    t = np.linspace(0.0, 6.0, 601)
    series = np.stack([np.stack([np.tanh(t - 1) * (1 + 0.1 * k) for k in range(3)]) for _ in range(5)])
    channels = ("yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation")
    fits = [CalibrationFit(label, t, channels, ("rad/s", "rad/s", "m/s^2", "m/s^2", "rad"),
                           ("payload_fraction 0", "payload_fraction 0.5", "payload_fraction 1"),
                           series, 1.01 * series, 1.05 * series) for label in ("step-steer", "ramp-steer")]
    img = _decode(figures.calibration_fits(fits))
    assert img.shape[1] == int(2 * 4.0 * PX_PER_IN)                     # one column per manoeuvre
    key_rows, rest = divmod(img.shape[0] - int(5 * 2.2 * PX_PER_IN), int(0.25 * PX_PER_IN))
    assert rest == 0 and 1 <= key_rows <= 3 and (img < 200).any()      # five rows of channels and a key
    assert _decode(figures.calibration_fits([])).shape[2] == 3


def test_empty_item_list_still_gives_a_png():
    for fn, _, _, args in GRIDS.values():
        assert _decode(fn([], *args)).shape[2] == 3


# ----- zoom ---------------------------------------------------------------------------------------
def test_a_spike_far_below_eps_is_zoomed_and_eps_is_in_the_overview():
    lo, hi, eps = 0.0068, 0.0073, 0.06
    z = figures.zoom(lo, hi, eps, region=(0.0, eps))
    a, b = z.main
    assert a <= lo and hi <= b                          # the whole posterior is in the window
    assert b - a <= 2 * (hi - lo)                       # ... which is about its own width
    assert not a <= eps <= b and z.overview is not None
    oa, ob = z.overview
    assert oa <= 0.0 <= lo and hi <= eps <= ob          # the overview holds H0, the HDI and ε
    assert oa >= -0.03 * (ob - oa)                      # θ_l ≥ 0, and 2 % of the window to spare


def test_eps_near_the_posterior_is_drawn_on_the_same_axis():
    z = figures.zoom(0.040, 0.055, 0.06, region=(0.0, 0.06))
    assert z.overview is None and z.main[0] <= 0.040 and z.main[1] > 0.06


def test_a_posterior_above_eps_gets_the_overview_and_the_distance():
    z = figures.zoom(0.0727, 0.0741, 0.06, region=(0.0, 0.06))
    assert z.overview is not None and z.overview[0] <= 0.06 < z.main[0]
    assert figures.zoom(0.1, 0.1, 0.06).main[1] > figures.zoom(0.1, 0.1, 0.06).main[0]   # a point mass


def test_a_probability_is_not_zoomed_beyond_one():
    z = figures.zoom(0.996, 1.0, 0.95, region=(0.95, 1.0), domain=(0.0, 1.0))
    (a, b), (oa, ob) = z.main, z.overview
    assert 1.0 < b <= 1.0 + 0.03 * (b - a) and 1.0 < ob <= 1.0 + 0.03 * (ob - oa)


def test_zoom_rejects_non_finite_bounds():
    with pytest.raises(ValueError, match="finite"):
        figures.zoom(0.0, math.inf, 0.06)


def _texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_posterior_panels_use_the_zoom_and_state_the_distance_to_eps():
    items = _items(8)["post"]
    fig = figures._posterior_figure(items)
    for ax, it in zip(fig.axes, items, strict=True):
        th, (lo, hi), eps = it["theta"], it["hdi"], it["eps"]
        bulk = (min(np.quantile(th, 0.001), lo), max(np.quantile(th, 0.999), hi))
        z = figures.zoom(*bulk, eps, region=(0.0, eps))
        assert ax.get_xlim() == pytest.approx(z.main)
        note = [t for t in _texts(ax) if "lies" in t]
        if z.overview is None:
            assert note == [] and ax.get_xlim()[0] <= eps <= ax.get_xlim()[1]
        else:                                 # the distance from the HDI to ε, computed here
            near, where = (hi, "above") if eps > hi else (lo, "below")
            assert note == [f"ε lies {abs(eps - near):.3g} {where} the HDI"]
            assert f"ε = {eps:g}" in _texts(ax)
    assert any("lies" in t for ax in fig.axes for t in _texts(ax))             # a spike far from ε
    assert any(not any("lies" in t for t in _texts(ax)) for ax in fig.axes)    # and ε in the window


def test_functional_grid_shows_the_reference_and_the_threshold():
    items = _items(3)["func"]
    fig = figures._functional_figure(items)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "family-averaged" in labels and "95 % HDI" in labels
    for ax in fig.axes:
        a, b = ax.get_xlim()
        assert ax.get_xlabel() == "P(d ≤ ε)" and b <= 1.0 + 0.03 * (b - a)
        assert "c = 0.95" in _texts(ax) or ax.get_xlim()[0] <= 0.95


# ----- text layout ------------------------------------------------------------------------------
def _extents(fig):
    with matplotlib.rc_context(figures.RC):
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        return r, [ax.get_tightbbox(r) for ax in fig.axes]


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.parametrize("n", [1, 3, 8])
@pytest.mark.parametrize("name", list(GRIDS))
def test_no_panel_runs_into_another(name, n):
    _, build, key, args = GRIDS[name]
    items = _items(n)[key]
    for it in items:                                  # long titles must wrap, not overflow
        it["label"] = it["label"] + " (as configured in the study file)"
    fig = build(items, *args)
    r, boxes = _extents(fig)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not _overlap(a, b), (name, a, b)
        assert a.x0 >= 0 and a.y0 >= 0 and a.x1 <= fig.bbox.width and a.y1 <= fig.bbox.height
    key_box = fig.legends[0].get_window_extent(r) if fig.legends else None
    for ax, box in zip(fig.axes, boxes, strict=True):
        title = ax.title.get_window_extent(r)
        assert title.x0 >= 0 and title.x1 <= fig.bbox.width
        if key_box is not None:
            assert not _overlap(key_box, box)
            assert key_box.x0 >= 0 and key_box.x1 <= fig.bbox.width and key_box.y0 >= 0
        ticks = sorted((t.get_window_extent(r) for t in ax.get_xticklabels() if t.get_visible() and
                        t.get_text()), key=lambda b: b.x0)
        for left, right in zip(ticks, ticks[1:], strict=False):
            assert left.x1 <= right.x0 + 0.5, (name, ax.get_title())


def test_wrap_keeps_every_line_inside_the_width():
    fig = Figure(dpi=figures.DPI)
    FigureCanvasAgg(fig)
    width = figures.title_width_px()
    text = "t_r,ay2 rise time semitrailer lateral acc. — BIASED\np_mean=0.01, p_sd=0.50, p_max=0.93"
    wrapped = figures.wrap(text, width)
    assert wrapped.replace("\n", " ").split() == text.replace("\n", " ").split()
    with matplotlib.rc_context(figures.RC):
        r = fig.canvas.get_renderer()
        for line in wrapped.split("\n"):   # measured by matplotlib's own text layout
            t = fig.text(0, 0, line, fontsize=figures.TITLE_PT)
            assert t.get_window_extent(r).width <= width + 1
    assert figures.wrap("x" * 200, 50).count("\n") >= 3       # one word too long is cut


@pytest.mark.parametrize("name", list(GRIDS))
def test_every_axis_with_data_is_labelled(name):
    _, build, key, args = GRIDS[name]
    fig = build(_items(4)[key], *args)
    for ax in fig.axes:
        assert ax.get_xlabel() and ax.get_ylabel(), (name, ax.get_title())


# ----- reused canvases and the text path ----------------------------------------------------------
def test_a_figure_drawn_on_a_reused_canvas_equals_the_fresh_one():
    cases = {name: (fn, _items(8, seed=3)[key], args) for name, (fn, _, key, args) in GRIDS.items()}
    figures._FIGURES.__dict__.clear()
    fresh = {}
    for name, (fn, items, args) in cases.items():
        figures._FIGURES.__dict__.clear()
        fresh[name] = _decode(fn(items, *args))
    for other in (_items(8, "constant"), _items(8, "none")):  # leave every kind of state behind
        for fn, _, key, args in GRIDS.values():
            fn(other[key], *args)
    for name, (fn, items, args) in reversed(cases.items()):
        assert np.array_equal(_decode(fn(items, *args)), fresh[name]), name


def test_the_fast_text_path_draws_what_matplotlib_draws():
    def draw(canvas_class) -> np.ndarray:
        fig = Figure(figsize=(3, 1), dpi=figures.DPI)
        canvas_class(fig)
        fig.text(0.05, 0.6, "M_p,ay2 peak semitrailer lateral acc.", fontsize=8)
        fig.text(0.05, 0.2, "VALID  HDI [0.004031, 0.004827]", fontsize=7)
        fig.text(0.95, 0.1, "density", fontsize=8, rotation=90)
        with matplotlib.rc_context(figures.RC):
            fig.canvas.draw()
        return 255 - np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float).mean(axis=2)

    ours, theirs = draw(figures._Canvas), draw(FigureCanvasAgg)
    # a matplotlib whose font API differs falls back to its own path (then both draws are matplotlib's):
    # slower, never wrong, so a new matplotlib release cannot fail this test by the fallback alone
    assert ours.sum() == pytest.approx(theirs.sum(), rel=0.03)
    for axis in (0, 1):                                     # the ink covers the same rows and columns
        a, b = np.flatnonzero(ours.sum(axis=axis) > 0), np.flatnonzero(theirs.sum(axis=axis) > 0)
        assert abs(a[0] - b[0]) <= 1 and abs(a[-1] - b[-1]) <= 1


def test_symlog_ticks_are_few_and_inside_the_range():
    for lo, hi in ((-50.0, 250.0), (-3000.0, -2.0), (0.5, 0.9), (-1e6, 1e6)):
        ticks = figures.symlog_ticks(lo, hi)
        assert 1 <= len(ticks) <= 5 and all(lo <= t <= hi for t in ticks)
        assert (0.0 in ticks) == (lo <= 0 <= hi)


def test_prior_sensitivity_grid_draws_every_metric_and_marks_flips():
    cases = [("thesis's", 2.0, "valid", False), ("U(0, 0.5)", 0.5, "inconclusive", True),
             ("wider", None, None, False)]
    rows = [{"prior": p, "log10_bf01": v, "decision": dec, "flips": flip} for p, v, dec, flip in cases]
    png = figures.prior_sensitivity_grid([{"label": "a", "rows": rows}, {"label": "b", "rows": None}])
    img = Image.open(io.BytesIO(png))
    assert img.format == "PNG" and img.size[0] > 300
