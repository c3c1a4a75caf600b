"""The report's figures (thesis Figs. 5.2–5.9, B.1–B.3, and three beyond the thesis), as PNG bytes.

Every function takes plain arrays/dicts (from the study's records) and returns PNG bytes;
:func:`png_data_uri` turns them into an inline ``data:`` URI for the HTML.

Speed (``bench/bench_figures.py``): a figure is a bare Agg :class:`~matplotlib.figure.Figure` (no
pyplot) whose panels sit at positions computed in inches (:func:`_grid`), every title, axis label
and the key at a fixed place, so that drawing never measures text to lay it out (matplotlib's
automatic title and label placement measures every tick label of every panel); titles are wrapped
to their panel's width beforehand, so they cannot run into the next panel. A figure of the same size
is emptied and drawn again rather than made anew (:func:`_take`: its axes, ticks and renderer are
kept), plain text is rasterized in one FreeType call and its bitmap kept (:class:`_Renderer`), and
the PNG is encoded from the RGB canvas at a fast zlib level (:data:`PNG_COMPRESS_LEVEL`).

Readability: every axis is labelled; posterior panels zoom on the posterior, and when the limit
(ε, or c for coverage) lies far outside that window an overview strip on top of the panel shows
the limit, the H0 region and the HDI on one scale, with the distance written out (:func:`zoom`).
"""

from __future__ import annotations

import base64
import functools
import io
import math
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib
import numpy as np
from matplotlib import ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle, StepPatch
from matplotlib.transforms import Bbox, ScaledTranslation
from PIL import Image

DPI = 72
#: zlib level of the PNGs: 3 takes a quarter less time than the default 6 for ~9 % more bytes
PNG_COMPRESS_LEVEL = 3
COLOURS = {
    "reference": "#1f77b4",
    "abstract": "#d62728",
    "eps": "#ff7f0e",
    "rope": "#2ca02c",
    "hdi": "black",
    "data": "0.35",
}
#: opacity of the shaded H0 region (the ROPE [0, ε] of θ_l)
REGION_ALPHA = 0.18
DECISION_COLOURS = {"valid": "#2ca02c", "inconclusive": "#e6b800", "invalid": "#d62728"}
NCOLS = 4
#: width and height of one metric panel's cell [in]
CELL = (3.0, 2.5)

# Fixed layout of a panel inside its cell, in inches (at 8 pt titles/labels, 7 pt tick labels).
TITLE_PT, LABEL_PT, TICK_PT, KEY_PT, NOTE_PT = 8.0, 8.0, 7.0, 7.0, 6.5
LINE_IN = 1.2 * 1.165 * TITLE_PT / 72      # one more line of title text (DejaVu Sans line height)
MARGIN = {"left": 0.62, "right": 0.14, "bottom": 0.42, "top": 0.12, "title_pad": 4 / 72}
KEY_IN = 0.25                               # one row of the key (legend) under a grid
SUPTITLE_IN = 1 / 3                         # the figure title row above a grid

#: matplotlib settings of every figure; ``font.sans-serif`` holds only the font matplotlib picks
#: anyway (the first of its default list), so that no text looks through ten absent fonts
RC = {
    "font.sans-serif": ["DejaVu Sans"],
    "axes.titlesize": TITLE_PT,
    "axes.labelsize": LABEL_PT,
    "xtick.labelsize": TICK_PT,
    "ytick.labelsize": TICK_PT,
    "legend.fontsize": KEY_PT,
    "axes.formatter.limits": (-4, 5),
    "axes.formatter.use_mathtext": False,
}


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` for an ``<img src=...>``."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _styled(fn: Callable[..., Figure]) -> Callable[..., Figure]:
    """Run a figure builder under :data:`RC` (the settings are read when the figure is drawn)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(RC):
            return fn(*args, **kwargs)

    return wrapper


class _Renderer(RendererAgg):
    """Agg renderer that rasterizes a plain (non-math) horizontal or vertical text in one FreeType call
    and keeps the bitmap, so a text drawn again (tick labels, axis labels, the key) is only blitted.

    matplotlib ≥ 3.11 draws text glyph by glyph from Python; this is the one-call path of the
    versions before it (the text at a whole-pixel position, as there). Anything else — mathtext,
    other angles, or a matplotlib whose font API differs — goes to matplotlib's own path."""

    bitmaps: dict[tuple, tuple] = {}
    BITMAPS_MAX = 4096
    fast = True

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if ismath or angle not in (0.0, 90.0) or not _Renderer.fast:
            return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
        try:
            image, xo, yo, descent = self._bitmap(s, prop, bool(gc.get_antialiased()))
            rad = math.radians(angle)
            self._renderer.draw_text_image(image, round(x + xo + descent * math.sin(rad)),
                                           round(y + yo + descent * math.cos(rad)) + 1, angle, gc)
        except (AttributeError, TypeError, ValueError):  # a matplotlib without that API
            _Renderer.fast = False
            return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)

    def _bitmap(self, s: str, prop, antialiased: bool) -> tuple:
        flags = get_hinting_flag()
        key = (s, tuple(prop.get_family()), prop.get_style(), prop.get_variant(), prop.get_weight(),
               prop.get_stretch(), prop.get_size_in_points(), prop.get_file(), antialiased, self.dpi,
               flags, tuple(matplotlib.rcParams["font.sans-serif"]))
        hit = self.bitmaps.get(key)
        if hit is None:
            font = self._prepare_font(prop)
            font.set_text(s, 0, flags=flags)
            font.draw_glyphs_to_bitmap(antialiased=antialiased)
            xo, yo = font.get_bitmap_offset()
            hit = (np.array(font.get_image()), xo / 64.0, yo / 64.0, font.get_descent() / 64.0)
            if len(self.bitmaps) >= self.BITMAPS_MAX:
                self.bitmaps.clear()
            self.bitmaps[key] = hit
        return hit


class _Canvas(FigureCanvasAgg):
    """The Agg canvas with :class:`_Renderer`."""

    def get_renderer(self):
        w, h = self.get_width_height(physical=True)
        key = (w, h, self.figure.dpi)
        if getattr(self, "_renderer_key", None) != key:
            self.renderer = _Renderer(w, h, self.figure.dpi)
            self._renderer_key = key
        return self.renderer


def _png(fig: Figure) -> bytes:
    """Draw ``fig`` on its Agg canvas and encode it as an RGB PNG (no alpha channel: the background is
    opaque white)."""
    with matplotlib.rc_context(RC):
        fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    buf = io.BytesIO()
    Image.fromarray(rgba[..., :3]).save(buf, format="png", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


# ----- text -----------------------------------------------------------------------------------
@functools.lru_cache(maxsize=4096)
def _text_width(text: str, size: float) -> float:
    """Width [px at :data:`DPI`] of one line of ``text`` in the default font at ``size`` pt."""
    from matplotlib.font_manager import FontProperties, findfont, get_font

    with matplotlib.rc_context(RC):
        font = get_font(findfont(FontProperties(size=size)))
    font.set_size(size, DPI)
    font.set_text(text, 0.0)
    return font.get_width_height()[0] / 64.0


def wrap(text: str, width_px: float, size: float = TITLE_PT) -> str:
    """``text`` with its lines broken at spaces (or, for a single over-long word, anywhere) so that
    no line is wider than ``width_px`` in the default font at ``size`` pt."""
    out: list[str] = []
    for para in text.split("\n"):
        line = ""
        for word in para.split(" "):
            cand = f"{line} {word}" if line else word
            if not line or _text_width(cand, size) <= width_px:
                line = cand
                continue
            out.append(line)
            line = word
        while _text_width(line, size) > width_px and len(line) > 1:   # one word too long
            k = len(line) - 1
            while k > 1 and _text_width(line[:k], size) > width_px:
                k -= 1
            out.append(line[:k])
            line = line[k:]
        out.append(line)
    return "\n".join(out)


def _compact(value: float, _pos: Any = None) -> str:
    """A tick label of at most 3 significant digits, exponent without padding: 0.006, 2.5e4, 1e-05."""
    s = f"{value:.3g}"
    if "e" in s:
        mant, exp = s.split("e")
        s = f"{mant}e{int(exp)}"
    return "0" if s in ("-0", "0") else s


_COMPACT = ticker.FuncFormatter(_compact)


# ----- layout ---------------------------------------------------------------------------------
@dataclass
class Grid:
    """A figure of panels at fixed positions: ``axes[i]`` is the panel of item ``i``."""

    fig: Figure
    axes: list
    key_rows: int

    def key(self, handles: Mapping[str, Any]) -> None:
        """The key (legend) of the grid, ``{label: artist}``, in the rows reserved under the panels."""
        if not handles or not self.key_rows:
            return
        labels = list(handles)
        ncol, rows = key_layout(labels, self.fig.bbox.width)
        if rows > self.key_rows:  # more entries than declared: keep to the reserved rows
            ncol = math.ceil(len(labels) / self.key_rows)
        self.fig.legend(list(handles.values()), labels, loc="lower center", ncol=ncol, frameon=False,
                        bbox_to_anchor=(0.5, 0.03 / self.fig.get_figheight()), borderaxespad=0.0,
                        handlelength=KEY_HANDLE_EM, handletextpad=KEY_PAD_EM, columnspacing=KEY_SPACING_EM,
                        labelspacing=0.4)


#: the key's entries, in em of its font: handle length, handle–text gap, gap between columns
KEY_HANDLE_EM, KEY_PAD_EM, KEY_SPACING_EM = 1.6, 0.8, 1.4


def key_layout(labels: Sequence[str], width_px: float) -> tuple[int, int]:
    """(columns, rows) of a key of ``labels`` on a figure ``width_px`` wide: the most columns whose
    widths fit (matplotlib fills a legend's columns with consecutive entries)."""
    n = len(labels)
    if n == 0:
        return 1, 0
    em = KEY_PT * DPI / 72
    widths = [(KEY_HANDLE_EM + KEY_PAD_EM) * em + _text_width(lb, KEY_PT) for lb in labels]
    for ncol in range(n, 0, -1):
        cols = [c for c in np.array_split(np.asarray(widths), ncol) if c.size]
        if sum(float(c.max()) for c in cols) + (len(cols) - 1) * KEY_SPACING_EM * em <= 0.96 * width_px:
            return ncol, math.ceil(n / ncol)
    return 1, n


def title_width_px(cell_width: float = CELL[0]) -> float:
    """Width [px] a panel title may take: centred over the panel, it may reach the right edge of the
    cell and as far left, minus a small gap."""
    axes_w = cell_width - MARGIN["left"] - MARGIN["right"]
    return (axes_w + 2 * MARGIN["right"] - 0.06) * DPI


def _grid(titles: Sequence[str], *, cell: tuple[float, float] = CELL, ncols: int = NCOLS,
          key: Sequence[str] = (), suptitle: str | None = None, xlabel: str | None = None,
          ylabel: str | None = None) -> Grid:
    """A figure with one panel per title, ``ncols`` per row, each in a ``cell`` (width, height) [in],
    with rows under the panels for a key of (at most) the labels ``key`` (:func:`key_layout`).

    Titles are wrapped to :func:`title_width_px`; the space above every panel is that of the longest
    title, so a title never reaches the row above. Axis labels sit at fixed distances from the axes.
    The figure comes from :func:`_take` (a fresh one, or the last one of that size, emptied).
    """
    n = max(len(titles), 1)
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    cw, ch = cell
    key_rows = key_layout(list(dict.fromkeys(key)), cw * ncols * DPI)[1]
    key_in = KEY_IN * key_rows
    sup_in = SUPTITLE_IN if suptitle else 0.0
    W, H = cw * ncols, ch * nrows + key_in + sup_in
    fig = _take(W, H, len(titles))
    wrapped = [wrap(t, title_width_px(cw)) for t in titles]
    lines = max((t.count("\n") + 1 for t in wrapped), default=1)
    top = MARGIN["top"] + MARGIN["title_pad"] + TITLE_PT / 72 + (lines - 1) * LINE_IN
    aw, ah = cw - MARGIN["left"] - MARGIN["right"], ch - top - MARGIN["bottom"]
    for i, (ax, title) in enumerate(zip(fig.axes, wrapped, strict=True)):
        r, c = divmod(i, ncols)
        x0 = c * cw + MARGIN["left"]
        y0 = key_in + (nrows - 1 - r) * ch + MARGIN["bottom"]
        ax.set_position((x0 / W, y0 / H, aw / W, ah / H))
        ax.set_title(title, y=1.0, pad=MARGIN["title_pad"] * 72)
        ax.set_xlabel(xlabel or "")
        ax.set_ylabel(ylabel or "")
    if suptitle:
        fig.text(0.5, 1 - 0.08 / H, suptitle, ha="center", va="top", fontsize=10)
    return Grid(fig, list(fig.axes), key_rows)


#: per thread, the last figure of each (width, height, panels): drawing a figure again is cheaper
#: than making a new one (its axes, ticks, renderer and text-extent cache are kept)
_FIGURES = threading.local()


def _take(width: float, height: float, n: int) -> Figure:
    """A figure of ``width`` × ``height`` inches with ``n`` empty axes: this thread's last one of
    that size, emptied by :func:`_empty`, or a new one."""
    pool = _FIGURES.__dict__.setdefault("figures", {})
    key = (round(width, 6), round(height, 6), n)
    fig = pool.get(key)
    if fig is None:
        fig = Figure(figsize=(width, height), dpi=DPI)
        _Canvas(fig)
        for _ in range(n):
            ax = fig.add_axes((0, 0, 1, 1))
            _fix_label_positions(ax)
        pool[key] = fig
    else:
        for artist in (*fig.legends, *fig.texts):
            artist.remove()
    for ax in fig.axes:
        _empty(ax)
    return fig


def _fix_label_positions(ax) -> None:
    """Axis labels at fixed distances [in] from the axes (instead of measured from the tick labels)."""
    dpi_scale = ax.figure.dpi_scale_trans
    x_off = ScaledTranslation(0, -(3.5 + 3.5 + TICK_PT + 3) / 72, dpi_scale)
    y_off = ScaledTranslation(-(MARGIN["left"] - 0.08 - LABEL_PT * 1.2 / 72), 0, dpi_scale)
    ax.xaxis.set_label_coords(0.5, 0.0, ax.transAxes + x_off)
    ax.yaxis.set_label_coords(0.0, 0.5, ax.transAxes + y_off)


def _empty(ax) -> None:
    """Return ``ax`` to the state of a new panel: no artists, linear scales, autoscaled limits, the
    grid's locators and formatters (what the figure functions change, and nothing else, is reset)."""
    for artist in (*ax.lines, *ax.patches, *ax.collections, *ax.texts, *ax.images, *ax.artists):
        artist.remove()
    ax.containers.clear()
    for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
        if scale != "linear":
            (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("linear")
        axis.set_major_locator(ticker.MaxNLocator(4))
        axis.set_minor_locator(ticker.NullLocator())
        axis.set_major_formatter(ticker.ScalarFormatter() if axis is ax.xaxis else _COMPACT)
    ax.set_aspect("auto", adjustable="box")
    ax.ignore_existing_data_limits = True
    ax.dataLim.set_points(Bbox.null().get_points())
    ax.set_autoscale_on(True)
    ax.set_xlim(0, 1, auto=True)
    ax.set_ylim(0, 1, auto=True)
    ax.set_visible(True)


def _no_data(ax, text: str = "no analysis") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=8, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel("")
    ax.set_ylabel("")


def _note(ax, text: str, y: float) -> None:
    """A short remark across the middle of a panel (axes fraction ``y``)."""
    ax.text(0.5, y, text, transform=ax.transAxes, ha="center", va="center", fontsize=NOTE_PT, color="0.25")


def _finite(x) -> np.ndarray:
    """``x`` as a flat float array of its finite values (``None``: empty)."""
    if x is None:
        return np.empty(0)
    x = np.asarray(x, dtype=float).ravel()
    return x[np.isfinite(x)]


def _window(lo: float, hi: float, pad: float = 0.05) -> tuple[float, float]:
    """[lo, hi] widened by ``pad`` of its width on both sides; a point gets a width of its own."""
    span = hi - lo
    if not span > 0:
        span = max(abs(lo) * 0.02, 1e-9)
        return lo - span, hi + span
    return lo - pad * span, hi + pad * span


def _hist(ax, x: np.ndarray, bins: int, colour: str, alpha: float, density: bool = True,
          window: tuple[float, float] | None = None, fill: bool = True, **kw):
    """A histogram of ``x`` over ``window`` drawn as one artist (``ax.hist`` draws one patch per bin,
    which is slow); returns the artist and the bar heights."""
    rng = window or _window(float(x.min()), float(x.max()), 0.0)
    counts, edges = np.histogram(x, bins=bins, range=rng, density=density)
    patch = StepPatch(counts, edges, fill=fill, color=colour, alpha=alpha, **kw)
    ax.add_artist(patch)  # the data limits from the bin edges, not from every step of the outline
    ax.update_datalim([(edges[0], 0.0), (edges[-1], float(counts.max(initial=0.0)))])
    return patch, counts


def _decision(dec: Any) -> str:
    return str(dec or "").upper()


# ----- inputs ---------------------------------------------------------------------------------
def uncertain_histograms(values: Mapping[str, np.ndarray]) -> bytes:
    """Fig. 5.2: histogram of each sampled uncertain parameter (e.g. payload fraction ~ U(0, 1))."""
    return _png(_uncertain_figure(values))


@_styled
def _uncertain_figure(values: Mapping[str, np.ndarray]) -> Figure:
    names = list(values)
    data = {name: _finite(values[name]) for name in names}
    g = _grid([f"{name} (N = {data[name].size})" for name in names], cell=(4.0, CELL[1]), ylabel="count")
    for ax, name in zip(g.axes, names, strict=False):
        v = data[name]
        if v.size == 0:
            _no_data(ax, "no samples")
            continue
        _, counts = _hist(ax, v, min(30, max(5, int(np.sqrt(v.size)))), COLOURS["reference"], 0.8,
                          density=False)
        ax.set_xlim(*_window(float(v.min()), float(v.max())))
        ax.set_ylim(0, 1.05 * max(float(counts.max()), 1.0))
        ax.set_xlabel(name)
    return g.fig


_SERIES = (
    ("ay1", "tractor lateral acceleration a_y1", "a_y1 [m/s²]"),
    (None, "trajectory", "y [m]"),
    ("yaw_rate1", "tractor yaw rate", "ψ̇1 [rad/s]"),
    ("yaw_rate2", "semitrailer yaw rate", "ψ̇2 [rad/s]"),
    ("ay2", "semitrailer lateral acceleration a_y2", "a_y2 [m/s²]"),
    ("articulation", "articulation angle", "articulation [rad]"),
)


def _one_sample(ds):
    return ds.isel(sample=0) if "sample" in ds.dims else ds


def vehicle_responses(reference, abstract, title: str) -> bytes:
    """Figs. 5.3–5.5 and B.1–B.3: zero-payload responses and trajectories, abstract vs reference.

    ``reference`` and ``abstract`` are (time,) or one-sample (sample, time) Datasets with the
    variables of :data:`bayesval.vehicles.outputs.VARIABLES`.
    """
    return _png(_responses_figure(reference, abstract, title))


@_styled
def _responses_figure(reference, abstract, title: str) -> Figure:
    ref, ab = _one_sample(reference), _one_sample(abstract)
    models = ((ref, "reference (I.M.)", COLOURS["reference"]), (ab, "abstract (A.M.)", COLOURS["abstract"]))
    keys = [name for _, name, _ in models] + ["front axle (trajectory)", "rear axle (trajectory)"]
    g = _grid([label for _, label, _ in _SERIES], cell=(4.0, CELL[1]), ncols=3, key=keys, suptitle=title)
    for ax, (var, _, ylabel) in zip(g.axes, _SERIES, strict=True):
        ax.set_ylabel(ylabel)
        if var is None:
            for ds, _name, c in models:
                if "x_front_axle" in ds:
                    ax.plot(ds["x_front_axle"], ds["y_front_axle"], color=c, lw=1.2)
                if "x_rear_axle" in ds:
                    ax.plot(ds["x_rear_axle"], ds["y_rear_axle"], color=c, lw=1.0, ls="--")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
        else:
            for ds, _name, c in models:
                if var in ds:
                    ax.plot(ds["time"], ds[var], color=c, lw=1.2)
            ax.set_xlabel("time [s]")
        ax.yaxis.set_major_formatter(ticker.ScalarFormatter())
    handles = [Line2D([], [], color=c, lw=1.2) for _, _, c in models]
    handles += [Line2D([], [], color="0.3", lw=1.2), Line2D([], [], color="0.3", lw=1.0, ls="--")]
    g.key(dict(zip(keys, handles, strict=True)))
    return g.fig


def calibration_fits(fits: Sequence[Any]) -> bytes:
    """The calibration's fit (beyond the thesis; ``docs/calibration.md``): per calibration manoeuvre
    (column) and compared channel (row) the reference (solid), the calibrated abstract model (dashed)
    and the model before calibration (dotted), one colour per point of the uncertain parameters.

    Each fit has ``label``, ``t`` (time,) [s], ``channels``, ``units``, ``points`` (names) and
    ``reference``, ``calibrated``, ``start`` (channel, point, time) — a
    :class:`bayesval.study.records.CalibrationFit`."""
    return _png(_calibration_figure(fits))


@_styled
def _calibration_figure(fits: Sequence[Any]) -> Figure:
    channels = list(fits[0].channels) if fits else []
    units = dict(zip(channels, fits[0].units, strict=True)) if fits else {}
    titles = [f"{f.label}: {c}" for c in channels for f in fits]
    points = list(fits[0].points) if fits else []
    key = [f"reference, {p}" for p in points] + ["calibrated (dashed)", "before calibration (dotted)"]
    g = _grid(titles or ["no calibration fit"], cell=(4.0, 2.2), ncols=max(len(fits), 1), key=key,
              xlabel="time [s]")
    handles: dict[str, Any] = {}
    for i, ax in enumerate(g.axes):
        if not fits:
            _no_data(ax, "no fit stored")
            continue
        c, j = divmod(i, len(fits))
        f = fits[j]
        for k, name in enumerate(points):
            colour = f"C{k}"
            handles[f"reference, {name}"] = ax.plot(f.t, f.reference[c, k], color=colour, lw=1.4)[0]
            ax.plot(f.t, f.calibrated[c, k], color=colour, lw=1.0, ls="--")
            ax.plot(f.t, f.start[c, k], color=colour, lw=0.8, ls=":")
        ax.set_ylabel(f"{channels[c]} [{units.get(channels[c], '')}]")
        ax.yaxis.set_major_formatter(ticker.ScalarFormatter())
    handles["calibrated (dashed)"] = Line2D([], [], color="0.3", lw=1.0, ls="--")
    handles["before calibration (dotted)"] = Line2D([], [], color="0.3", lw=0.8, ls=":")
    if fits:
        g.key(handles)
    return g.fig


# ----- per test case ------------------------------------------------------------------------
def d_histograms(items: Sequence[dict[str, Any]]) -> bytes:
    """Fig. 5.6: histogram (density) of d per metric with the chosen likelihood's fitted pdf.

    Each item: ``label``, ``d`` (array), ``density_x`` and ``density`` (the fitted pdf on a grid, or
    None), ``family_name``.
    """
    return _png(_d_histograms_figure(items))


@_styled
def _d_histograms_figure(items: Sequence[dict[str, Any]]) -> Figure:
    data = [_finite(it.get("d")) for it in items]
    titles = []
    for it, d in zip(items, data, strict=True):
        fam = it.get("family_name") or ""
        titles.append(f"{it['label']}\nN = {d.size}" + (f", fitted {fam}" if fam and d.size else ""))
    g = _grid(titles, key=["histogram of d", "fitted likelihood pdf"], xlabel="d", ylabel="density")
    handles: dict[str, Any] = {}
    for ax, it, d in zip(g.axes, items, data, strict=False):
        if d.size == 0:
            _no_data(ax, "no usable samples")
            continue
        window = _window(float(d.min()), float(d.max()), 0.0)
        bins = min(50, max(10, int(np.sqrt(d.size))))
        hist, counts = _hist(ax, d, bins, COLOURS["data"], 0.55, window=window)
        handles.setdefault("histogram of d", hist)
        top = float(counts.max())
        x, pdf = it.get("density_x"), it.get("density")
        if x is not None and pdf is not None:
            (line,) = ax.plot(x, pdf, color=COLOURS["abstract"], lw=1.4)
            handles.setdefault("fitted likelihood pdf", line)
            finite = np.asarray(pdf, dtype=float)
            finite = finite[np.isfinite(finite)]
            if finite.size:  # a pdf with a pole (at 0, say) leaves the panel at twice the tallest bar
                top = max(top, min(float(finite.max()), 2 * top))
        ax.set_xlim(*_window(*window))
        ax.set_ylim(0, 1.05 * top if top > 0 else 1.0)
    g.key(handles)
    return g.fig


def group_histograms(items: Sequence[dict[str, Any]]) -> bytes:
    """Measured runs (§6.3): per metric the abstract model's distribution of x over the campaign (its
    histogram) and the measured runs (a rug and their mean), in the metric's unit.

    Each item: ``label``, ``abstract`` and ``measured`` (arrays, or None for a metric without them).
    """
    return _png(_group_histograms_figure(items))


@_styled
def _group_histograms_figure(items: Sequence[dict[str, Any]]) -> Figure:
    groups = [(_finite(it.get("abstract")), _finite(it.get("measured"))) for it in items]
    titles = [f"{it['label']}\nN_A = {a.size}, N_M = {m.size}"
              for it, (a, m) in zip(items, groups, strict=True)]
    g = _grid(titles, key=["abstract model x_A", "measured runs x_M", "means"], xlabel="x",
              ylabel="density")
    handles: dict[str, Any] = {}
    for ax, (a, m) in zip(g.axes, groups, strict=False):
        if a.size == 0 or m.size == 0:
            _no_data(ax, "no measured runs" if m.size == 0 else "no usable samples")
            continue
        window = _window(float(min(a.min(), m.min())), float(max(a.max(), m.max())), 0.0)
        bins = min(50, max(10, int(np.sqrt(a.size))))
        hist, counts = _hist(ax, a, bins, COLOURS["abstract"], 0.45, window=window)
        handles.setdefault("abstract model x_A", hist)
        top = float(counts.max(initial=0.0)) or 1.0
        rug = ax.vlines(m, 0.0, 0.12 * top, color=COLOURS["reference"], lw=1.2)
        handles.setdefault("measured runs x_M", rug)
        for x, colour in ((a.mean(), COLOURS["abstract"]), (m.mean(), COLOURS["reference"])):
            line = ax.axvline(x, color=colour, lw=1.0, ls="--")
            handles.setdefault("means", line)
        ax.set_xlim(*_window(*window))
        ax.set_ylim(0, 1.05 * top)
    g.key(handles)
    return g.fig


def _kde(x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Gaussian KDE with Scott's bandwidth on an equispaced ``grid``, per row of ``x`` (a 1-D ``x``
    gives one curve). Each row is binned linearly onto the grid extended by 4 bandwidths on both
    sides and convolved with the kernel cut at 4 bandwidths — O(n + grid · bandwidth/dx) per row
    instead of O(n · grid); binning and cut-off errors are below 1e-3 of the peak, far below a
    figure's resolution. Rows with fewer than 2 distinct values give zeros."""
    one = np.ndim(x) == 1
    x = np.atleast_2d(np.asarray(x, dtype=float))
    out = np.zeros((x.shape[0], grid.size))
    dx = grid[1] - grid[0] if grid.size > 1 else 0.0
    if not dx > 0:
        return out[0] if one else out
    for k, row in enumerate(x):
        row = row[np.isfinite(row)]
        if row.size < 2 or np.ptp(row) == 0:
            continue
        h = 1.06 * np.std(row) * row.size ** (-0.2)
        pad = int(np.ceil(4 * h / dx))
        m = grid.size + 2 * pad
        pos = (row - grid[0]) / dx + pad
        pos = pos[(pos >= 0) & (pos <= m - 1)]
        i = np.minimum(pos.astype(int), m - 2)
        w = pos - i
        counts = np.bincount(i, 1.0 - w, m) + np.bincount(i + 1, w, m)
        kernel = np.exp(-0.5 * (np.arange(-pad, pad + 1) * dx / h) ** 2)
        out[k] = np.convolve(counts, kernel, mode="valid") / (row.size * h * np.sqrt(2 * np.pi))
    return out[0] if one else out


def ppc_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Fig. 5.7: KDE of observed d (black), of posterior predictive draws (thin blue) and their mean
    (dashed), with the Bayesian p-values Pr(T_sim ≥ T_obs | d) in the title.

    Each item: ``label``, ``d``, ``predictive`` (draws × n array or None), ``p_values``, ``biased``.
    """
    return _png(_ppc_figure(items))


@_styled
def _ppc_figure(items: Sequence[dict[str, Any]]) -> Figure:
    titles = []
    for it in items:
        pv = it.get("p_values") or {}
        ptxt = ", ".join(f"p_{k}={v:.2f}" for k, v in pv.items() if isinstance(v, int | float))
        titles.append(it["label"] + (" — BIASED" if it.get("biased") else "") + (f"\n{ptxt}" if ptxt else ""))
    g = _grid(titles, key=["predictive draws", "mean predictive", "observed d"], xlabel="d", ylabel="density")
    handles: dict[str, Any] = {}
    for ax, it in zip(g.axes, items, strict=False):
        d = _finite(it.get("d"))
        pred = it.get("predictive")
        if d.size == 0 or pred is None or np.size(pred) == 0:
            _no_data(ax, "no posterior predictive draws")
            continue
        pred = np.atleast_2d(np.asarray(pred, dtype=float))
        with np.errstate(all="ignore"):
            lo = min(np.nanquantile(pred, 0.005), d.min())
            hi = max(np.nanquantile(pred, 0.995), d.max())
        grid = np.linspace(*_window(lo, hi, 0.0), 200)
        dens = _kde(pred, grid)
        segs = np.stack([np.broadcast_to(grid, dens.shape), dens], axis=-1)
        handles.setdefault("predictive draws", ax.add_collection(
            LineCollection(segs, colors=COLOURS["reference"], alpha=0.15, linewidths=0.7)))
        (mean,) = ax.plot(grid, dens.mean(axis=0), color=COLOURS["reference"], ls="--", lw=1.2)
        (obs,) = ax.plot(grid, _kde(d, grid), color="black", lw=1.4)
        handles.setdefault("mean predictive", mean)
        handles.setdefault("observed d", obs)
        top = max(float(np.max(dens, initial=0.0)), float(np.max(obs.get_ydata(), initial=0.0)))
        if np.ptp(d) == 0:
            _note(ax, f"every d = {d[0]:.4g}: no density to estimate", 0.5)
        ax.set_xlim(grid[0], grid[-1])
        ax.set_ylim(0, 1.05 * top if top > 0 else 1.0)
    g.key(handles)
    return g.fig


# ----- zoom on a posterior ----------------------------------------------------------------------
@dataclass(frozen=True)
class Zoom:
    """x-limits of a posterior panel (``main``) and, when the threshold lies too far outside them to
    be shown on the same scale, of the overview strip drawn on top of the panel (``overview``: None
    when ``main`` shows the threshold)."""

    main: tuple[float, float]
    overview: tuple[float, float] | None

    @property
    def shows_threshold_in_main(self) -> bool:
        return self.overview is None


#: the threshold joins the zoomed window if that makes it at most this many times wider
MAX_STRETCH = 3.0


def zoom(lo: float, hi: float, threshold: float, *, region: tuple[float, float] | None = None,
         domain: tuple[float | None, float | None] = (0.0, None), max_stretch: float = MAX_STRETCH) -> Zoom:
    """Where a posterior panel looks: the window over the posterior's bulk [lo, hi] (e.g. its 0.1 %
    and 99.9 % quantiles joined with the HDI) with a margin of 25 % of its width on each side, widened
    to include ``threshold`` when that makes it at most ``max_stretch`` times wider; otherwise an
    overview [min(lo, threshold, region), max(hi, threshold, region)] (padded 5 %) for the strip that
    shows both. ``region``: the finite H0 interval, kept in the overview. ``domain``: no window
    reaches more than 2 % of its width beyond it (θ_l and d are ≥ 0, a probability ≤ 1; None:
    unbounded)."""
    if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(threshold)):
        raise ValueError(f"zoom needs finite bounds, got lo={lo}, hi={hi}, threshold={threshold}")
    lo, hi = min(lo, hi), max(lo, hi)

    def clip(w: tuple[float, float]) -> tuple[float, float]:
        """``w`` cut at the domain, with 2 % of its width to spare (a mass on the bound stays visible)."""
        a, b = w
        spare = 0.02 * (b - a)
        if domain[0] is not None:
            a = max(a, min(domain[0], lo) - spare)
        if domain[1] is not None:
            b = min(b, max(domain[1], hi) + spare)
        return a, b

    a, b = clip(_window(lo, hi, 0.25))
    width = b - a
    wide = clip((min(a, threshold - 0.08 * width), max(b, threshold + 0.08 * width)))
    if wide[1] - wide[0] <= max_stretch * width:
        return Zoom(wide, None)
    pts = [lo, hi, threshold] + [v for v in (region or ()) if math.isfinite(v)]
    return Zoom((a, b), clip(_window(min(pts), max(pts), 0.05)))


def _bulk(draws: np.ndarray, hdi: tuple[float, float] | None) -> tuple[float, float]:
    """The range a posterior panel zooms on: the 0.1 %–99.9 % quantiles of the draws and the HDI."""
    lo, hi = np.quantile(draws, [0.001, 0.999])
    if hdi is not None and all(math.isfinite(v) for v in hdi):
        lo, hi = min(lo, hdi[0]), max(hi, hdi[1])
    return float(lo), float(hi)


def _key_names(region: str, threshold: str, hdi_prob: float, reference: str | None = None) -> dict[str, str]:
    """The key's labels of the parts of a posterior panel."""
    names = {"draws": "posterior draws", "reference": reference, "region": region, "threshold": threshold,
             "hdi": f"{100 * hdi_prob:.0f} % HDI", "window": "zoomed window"}
    return {k: v for k, v in names.items() if v}


def _posterior_panel(ax, draws: np.ndarray, hdi, threshold: float, region: tuple[float, float],
                     symbol: str, handles: dict, names: Mapping[str, str], *,
                     reference: np.ndarray | None = None,
                     domain: tuple[float | None, float | None] = (0.0, None)) -> Zoom:
    """Histogram of ``draws`` zoomed by :func:`zoom`, the HDI bar, the H0 ``region`` shaded and the
    ``threshold`` line where the window shows them; otherwise the overview strip on top, with the
    distance from the HDI to the threshold written under it. ``handles[names[part]]``: the artist of
    each part for the key."""
    both = draws if reference is None or reference.size == 0 else np.concatenate([draws, reference])
    lo, hi = _bulk(both, hdi)
    z = zoom(lo, hi, threshold, region=region, domain=domain)
    a, b = z.main
    if np.ptp(draws) > 0:
        hist, counts = _hist(ax, draws, 60, COLOURS["reference"], 0.6, window=z.main)
        handles.setdefault(names["draws"], hist)
        peak = float(np.max(counts, initial=0.0))
    else:  # a point mass: one line of unit height
        (spike,) = ax.plot([draws[0]] * 2, [0.0, 1.0], color=COLOURS["reference"], lw=2)
        _note(ax, f"every draw = {draws[0]:.4g}", 0.45)
        handles.setdefault(names["draws"], spike)
        peak = 1.0
    if reference is not None and reference.size:
        if np.ptp(reference) > 0:
            ref, counts = _hist(ax, reference, 60, "black", 1.0, window=z.main, fill=False, lw=1.0)
            peak = max(peak, float(np.max(counts, initial=0.0)))
        else:
            (ref,) = ax.plot([reference[0]] * 2, [0.0, peak], color="black", lw=1.0)
        handles.setdefault(names["reference"], ref)
    peak = peak if peak > 0 else 1.0
    ax.set_ylim(0, peak * (1.85 if z.overview else 1.15))
    ax.set_xlim(a, b)
    ra, rb = max(region[0], a if z.overview else -np.inf), min(region[1], b if z.overview else np.inf)
    if ra < rb:  # where the window shows the H0 region
        handles.setdefault(names["region"], ax.axvspan(ra, rb, color=COLOURS["rope"], alpha=REGION_ALPHA))
    if z.overview is None:
        handles.setdefault(names["threshold"], ax.axvline(threshold, color=COLOURS["eps"], lw=1.2))
    if hdi is not None:
        (bar,) = ax.plot(hdi, [0.05 * peak] * 2, color=COLOURS["hdi"], lw=3, solid_capstyle="butt")
        handles.setdefault(names["hdi"], bar)
    if z.overview is not None:
        _overview_strip(ax, z, draws, hdi, threshold, region, symbol, handles, names)
    return z


#: where the overview strip sits in its panel (axes fractions: left, bottom, width, height)
STRIP = (0.04, 0.76, 0.92, 0.12)


def _overview_strip(ax, z: Zoom, draws, hdi, threshold, region, symbol: str, handles: dict,
                    names: Mapping[str, str]) -> None:
    """The strip on top of a zoomed panel: the whole range from the posterior to the threshold on one
    scale, with the H0 region, the threshold, the HDI (or the draws' range) and the zoomed window;
    drawn in the panel's axes coordinates (a scale of its own, no second axes)."""
    oa, ob = z.overview
    x0, y0, w, h = STRIP
    T = ax.transAxes

    def at(v: float) -> float:
        return x0 + w * (min(max(v, oa), ob) - oa) / (ob - oa)

    ax.add_artist(Rectangle((x0, y0), w, h, transform=T, facecolor="white", edgecolor="0.45", lw=0.6))
    ra, rb = at(region[0]), at(region[1])
    if rb > ra:
        handles.setdefault(names["region"], ax.add_artist(Rectangle(
            (ra, y0), rb - ra, h, transform=T, color=COLOURS["rope"], alpha=REGION_ALPHA, lw=0)))
    handles.setdefault(names["threshold"], ax.plot([at(threshold)] * 2, [y0, y0 + h], transform=T,
                                                   color=COLOURS["eps"], lw=1.2)[0])
    za, zb = at(z.main[0]), at(z.main[1])
    handles.setdefault(names["window"], ax.add_artist(Rectangle(
        (za, y0 + 0.15 * h), max(zb - za, 0.002), 0.7 * h, transform=T, facecolor="none", edgecolor="0.35",
        lw=0.8)))
    span = hdi if hdi is not None else (float(draws.min()), float(draws.max()))
    ax.plot([at(span[0]), at(span[1])], [y0 + h / 2] * 2, transform=T, color=COLOURS["hdi"], lw=3,
            solid_capstyle="butt")
    ax.plot([at(0.5 * (span[0] + span[1]))], [y0 + h / 2], transform=T, marker="|", ms=8, mew=1.6,
            color=COLOURS["hdi"])
    marks = [(threshold, f"{symbol} = {threshold:g}")]
    if oa <= 0.0 <= ob and abs(threshold) > 0.25 * (ob - oa):
        marks.append((0.0, "0"))
    for v, text in marks:
        x = at(v)
        ax.text(x, y0 - 0.015, text, transform=T, fontsize=NOTE_PT, va="top",
                ha="right" if x > 0.85 else "left" if x < 0.15 else "center")
    near = span[1] if threshold > span[1] else span[0]
    where = "above" if threshold > span[1] else "below"
    _note(ax, f"{symbol} lies {abs(threshold - near):.3g} {where} the HDI", 0.585)


def posterior_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Fig. 5.8: posterior of θ_l with its HDI (black bar) and the ROPE [0, ε] (green band), zoomed
    on the posterior; a limit far from the posterior is shown in an overview strip (:func:`zoom`).

    Each item: ``label``, ``theta`` (posterior draws), ``hdi`` (lo, hi), ``hdi_prob``, ``eps``,
    ``decision``.
    """
    return _png(_posterior_figure(items))


def _hdi(value) -> tuple[float, float] | None:
    if value is None:
        return None
    lo, hi = (float(v) for v in value)
    return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) else None


@_styled
def _posterior_figure(items: Sequence[dict[str, Any]]) -> Figure:
    titles = []
    for it in items:
        hdi = _hdi(it.get("hdi"))
        extra = _decision(it.get("decision")) + (f"  HDI [{hdi[0]:.4g}, {hdi[1]:.4g}]" if hdi else "")
        titles.append(it["label"] + (f"\n{extra}" if extra.strip() else ""))
    names = _key_names("ROPE [0, ε]", "ε", float(items[0].get("hdi_prob") or 0.95) if items else 0.95)
    g = _grid(titles, key=list(names.values()), xlabel="θ_l", ylabel="density")
    handles: dict[str, Any] = {}
    for ax, it in zip(g.axes, items, strict=False):
        th = _finite(it.get("theta"))
        if th.size == 0:
            _no_data(ax, "no posterior draws")
            continue
        eps = float(it["eps"])
        _posterior_panel(ax, th, _hdi(it.get("hdi")), eps, (0.0, eps), "ε", handles, names)
    g.key(handles)
    return g.fig


def functional_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Beyond the thesis: per metric the posterior of a functional F of d (coverage P(d ≤ ε), mean,
    median, a quantile) — histogram of its draws, its HDI (black bar), the H0 region shaded and the
    threshold that separates H0 from H1 (ε or the coverage c), zoomed as :func:`posterior_grid`.

    Each item: ``label``, ``draws`` (array), ``hdi`` (lo, hi), ``h0`` (lo, hi) the H0 interval,
    ``threshold``, ``decision``, ``xlabel`` (e.g. "P(d ≤ ε)" or "E[d]"); optional ``reference`` (a
    second set of draws, e.g. the family-averaged posterior, drawn as an outline) with its
    ``reference_label``, ``hdi_prob`` (0.95), ``threshold_label`` (default "ε" when H0 ends at
    the threshold, "c" when it starts there) and ``domain`` (lo, hi) the values F can take (default:
    [0, ∞) for non-negative draws, [0, 1] for a probability whose H0 ends at 1).
    """
    return _png(_functional_figure(items))


Domain = tuple[float | None, float | None]


def _domain(it: dict[str, Any], draws: np.ndarray, h0: tuple[float, float]) -> Domain:
    """The values a functional can take: the item's ``domain``, else ≥ 0 when every draw is, and ≤ 1
    when H0 ends at 1 and every draw is ≤ 1 (a probability such as coverage)."""
    if it.get("domain") is not None:
        lo, hi = it["domain"]
        return (None if lo is None else float(lo), None if hi is None else float(hi))
    return (0.0 if draws.min() >= 0 else None, 1.0 if h0[1] == 1.0 and draws.max() <= 1.0 else None)


@_styled
def _functional_figure(items: Sequence[dict[str, Any]]) -> Figure:
    titles = []
    for it in items:
        hdi = _hdi(it.get("hdi"))
        extra = _decision(it.get("decision")) + (f"  HDI [{hdi[0]:.4g}, {hdi[1]:.4g}]" if hdi else "")
        titles.append(it["label"] + (f"\n{extra}" if extra.strip() else ""))
    refs = [str(it.get("reference_label") or "reference") for it in items if it.get("reference") is not None]
    names = _key_names("H0 region", "threshold", float(items[0].get("hdi_prob") or 0.95) if items else 0.95,
                       refs[0] if refs else None)
    g = _grid(titles, key=list(names.values()), ylabel="density")
    handles: dict[str, Any] = {}
    for ax, it in zip(g.axes, items, strict=False):
        ax.set_xlabel(str(it.get("xlabel") or "F"))
        draws = _finite(it.get("draws"))
        if draws.size == 0:
            _no_data(ax, "no posterior draws")
            continue
        t = float(it["threshold"])
        h0 = tuple(float(v) for v in it.get("h0") or (-np.inf, t))
        symbol = it.get("threshold_label") or ("c" if h0[0] == t and h0[1] != t else "ε")
        ref = it.get("reference")
        ref = _finite(ref) if ref is not None else None
        ref_name = str(it.get("reference_label") or "reference")
        _posterior_panel(ax, draws, _hdi(it.get("hdi")), t, h0, symbol, handles,
                         {**names, "reference": ref_name}, reference=ref, domain=_domain(it, draws, h0))
    g.key(handles)
    return g.fig


def posterior_h0(log10_bf01: float | None, prior_h0: float) -> float | None:
    """Pr(H0 | d) = Pr(m = 0 | d) from log10 B01 and the prior (Eq. 2.13), without overflow."""
    if log10_bf01 is None:
        return None
    lo = log10_bf01 + math.log10(prior_h0 / (1.0 - prior_h0))
    if lo > 300:
        return 1.0
    if lo < -300:
        return 0.0
    return 1.0 / (1.0 + 10.0 ** (-lo))


def model_index_grid(items: Sequence[dict[str, Any]], prior_h0: float = 0.5) -> bytes:
    """Fig. 5.9: prior vs posterior probability of the model index m (0: θ_l ≤ ε, 1: θ_l > ε),
    with log10 B01 in the title. Each item: ``label``, ``log10_bf01``, ``error``, ``decision``."""
    return _png(_model_index_figure(items, prior_h0))


@_styled
def _model_index_figure(items: Sequence[dict[str, Any]], prior_h0: float = 0.5) -> Figure:
    titles = []
    for it in items:
        lb, err = it.get("log10_bf01"), it.get("error")
        txt = ""
        if lb is not None:
            txt = f"log10 B01 = {lb:.4g}" + (f" ± {err:.2g}" if err is not None else "")
            txt += f"  {_decision(it.get('decision'))}"
        titles.append(it["label"] + (f"\n{txt}" if txt else ""))
    g = _grid(titles, key=["prior", "posterior"], xlabel="model index m", ylabel="probability")
    handles: dict[str, Any] = {}
    x = np.array([0, 1])
    for ax, it in zip(g.axes, items, strict=False):
        p0 = posterior_h0(it.get("log10_bf01"), prior_h0)
        if p0 is None:
            _no_data(ax, "no model comparison")
            continue
        handles.setdefault("prior", ax.bar(x - 0.18, [prior_h0, 1 - prior_h0], width=0.36, color="0.7"))
        post = ax.bar(x + 0.18, [p0, 1 - p0], width=0.36, color=COLOURS["reference"])
        handles.setdefault("posterior", post)
        ax.set_xticks(x, ["m=0 (H0)", "m=1 (H1)"])
        ax.set_xlim(-0.6, 1.6)
        ax.set_ylim(0, 1.05)
    g.key(handles)
    return g.fig


def d_vs_covariate(items: Sequence[dict[str, Any]], covariate: str) -> bytes:
    """Beyond the thesis: d against a sampled parameter (e.g. payload fraction) with the ε line —
    where in the parameter range the abstract model stops being within its limit.

    Each item: ``label``, ``d``, ``x`` (covariate values of the same samples), ``eps``.
    """
    return _png(_d_vs_covariate_figure(items, covariate))


@_styled
def _d_vs_covariate_figure(items: Sequence[dict[str, Any]], covariate: str) -> Figure:
    pairs, titles = [], []
    for it in items:
        d, x = it.get("d"), it.get("x")
        if d is None or x is None or np.size(d) == 0 or np.size(d) != np.size(x):
            pairs.append(None)
            titles.append(it["label"])
            continue
        d, x = np.asarray(d, float).ravel(), np.asarray(x, float).ravel()
        ok = np.isfinite(d) & np.isfinite(x)
        d, x = d[ok], x[ok]
        pairs.append((x, d) if d.size else None)
        above = d > it["eps"]
        titles.append(f"{it['label']}\n{100 * above.mean() if d.size else 0:.0f} % of samples above "
                      f"ε = {it['eps']:g}")
    key = {"d ≤ ε": Line2D([], [], ls="", marker="o", ms=4, color=COLOURS["rope"]),
           "d > ε": Line2D([], [], ls="", marker="o", ms=4, color=COLOURS["abstract"]),
           "ε": Line2D([], [], color=COLOURS["eps"], lw=1.2)}
    g = _grid(titles, key=list(key), xlabel=covariate, ylabel="d")
    handles: dict[str, Any] = {}
    for ax, it, pair in zip(g.axes, items, pairs, strict=False):
        if pair is None:
            _no_data(ax)
            continue
        x, d = pair
        handles = key
        eps = float(it["eps"])
        above = d > eps
        ax.scatter(x[~above], d[~above], s=3, color=COLOURS["rope"], alpha=0.6, linewidths=0)
        ax.scatter(x[above], d[above], s=3, color=COLOURS["abstract"], alpha=0.6, linewidths=0)
        ax.axhline(eps, color=COLOURS["eps"], lw=1.2)
        ax.set_xlim(*_window(float(x.min()), float(x.max())))
        ax.set_ylim(*_window(min(float(d.min()), eps), max(float(d.max()), eps)))
    g.key(handles)
    return g.fig


def eps_scan_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Beyond the thesis: log10 B01 against ε (left axis) and both decisions against ε (markers:
    green valid, yellow inconclusive, red invalid; circles model comparison, squares parameter
    estimation). Each item: ``label``, ``scan`` (the results.json ``eps_scan``), ``eps``."""
    return _png(_eps_scan_figure(items))


def symlog_ticks(lo: float, hi: float, most: int = 5) -> list[float]:
    """At most ``most`` ticks in [lo, hi] for a symlog axis (linear in [-1, 1]): 0 and signed powers
    of ten, every k-th decade counted from the largest so that they fit; [lo, hi] itself when none."""
    top = max(abs(lo), abs(hi), 1.0)
    powers = [10.0**k for k in range(int(math.floor(math.log10(top))), -1, -1)]
    pos = [p for p in powers if lo <= p <= hi]
    neg = [-p for p in powers if lo <= -p <= hi]
    zero = [0.0] if lo <= 0 <= hi else []
    step = 1
    while len(zero) + len(pos[::step]) + len(neg[::step]) > most:
        step += 1
    return sorted(zero + pos[::step] + neg[::step]) or [lo, hi]


def _scan_arrays(scan) -> tuple[np.ndarray, np.ndarray] | None:
    if not scan or not scan.get("eps"):
        return None
    e = np.asarray(scan["eps"], float)
    lb = np.array([np.nan if v is None else v for v in scan.get("log10_bf01") or [None] * e.size], float)
    return (e, lb) if lb.size == e.size and (e > 0).all() else None


@_styled
def _eps_scan_figure(items: Sequence[dict[str, Any]]) -> Figure:
    arrays = [_scan_arrays(it.get("scan")) for it in items]
    titles = []
    for it, arr in zip(items, arrays, strict=True):
        txt = ""
        if arr is not None and np.isfinite(arr[1]).all() and arr[0].size > 1:
            at = np.interp(np.log(it["eps"]), np.log(arr[0]), arr[1])
            txt = f"log10 B01 at ε = {it['eps']:g}: {at:.3g}"
        elif arr is not None and arr[0].size == 1 and np.isfinite(arr[1]).all():
            txt = f"log10 B01 at ε = {arr[0][0]:g}: {arr[1][0]:.3g}"
        titles.append(it["label"] + (f"\n{txt}" if txt else ""))
    markers = {**{dec: Patch(color=colour) for dec, colour in DECISION_COLOURS.items()},
               "model comparison": Line2D([], [], ls="", marker="o", color="0.4", ms=4),
               "parameter estimation": Line2D([], [], ls="", marker="s", color="0.4", ms=4)}
    g = _grid(titles, key=["log10 B01", "configured ε", *markers], xlabel="ε", ylabel="log10 B01")
    handles: dict[str, Any] = {}
    for ax, it, arr in zip(g.axes, items, arrays, strict=False):
        if arr is None:
            _no_data(ax, "no ε scan")
            continue
        e, lb = arr
        scan = it["scan"]
        handles.setdefault("log10 B01", ax.plot(e, lb, color="black", lw=1.2)[0])
        ax.axhline(0, color="0.6", lw=0.6)
        handles.setdefault("configured ε", ax.axvline(it["eps"], color=COLOURS["eps"], lw=1.0, ls=":"))
        for k, (key, marker) in enumerate((("mc_decision", "o"), ("pe_decision", "s"))):
            decs = list(scan.get(key) or [])[: e.size]
            ok = np.array([dec in DECISION_COLOURS for dec in decs], dtype=bool)
            if ok.any():  # a strip of decision markers along the bottom (y in axes fraction)
                ax.scatter(e[: len(decs)][ok], np.full(ok.sum(), 0.06 + 0.09 * k), marker=marker, s=14,
                           c=[DECISION_COLOURS[dec] for dec in decs if dec in DECISION_COLOURS],
                           transform=ax.get_xaxis_transform(), clip_on=False, zorder=3)
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=1.0)
        ticks = sorted({float(e.min()), float(it["eps"]), float(e.max())})
        ax.xaxis.set_major_locator(ticker.FixedLocator(ticks))
        ax.xaxis.set_major_formatter(_COMPACT)
        ax.xaxis.set_minor_locator(ticker.NullLocator())
        finite = lb[np.isfinite(lb)]
        ylo, yhi = min(float(finite.min(initial=0.0)), 0.0), max(float(finite.max(initial=0.0)), 0.0)
        ax.yaxis.set_major_locator(ticker.FixedLocator(symlog_ticks(ylo, yhi)))
        # the curve and the zero line in the upper 3/4 of the panel, the decision markers below them
        scale = ax.yaxis.get_transform()
        slo, shi = scale.transform([ylo, yhi])
        span = (shi - slo) or 1.0
        ax.set_ylim(*scale.inverted().transform([slo - span / 3, shi + span / 20]))
        ax.yaxis.set_major_formatter(_COMPACT)
        ax.yaxis.set_minor_locator(ticker.NullLocator())
        lo, hi = float(e.min()), float(e.max())
        ax.set_xlim(*((lo / 1.15, hi * 1.15) if hi > lo else (lo / 2, lo * 2)))
    if handles:
        handles.update(markers)
    g.key(handles)
    return g.fig


def prior_sensitivity_grid(items: Sequence[dict[str, Any]]) -> bytes:
    """Beyond the thesis: the thesis's log10 B01 of each metric under each prior of the sensitivity
    study (:mod:`bayesval.hypothesis.prior_sensitivity`), one marker per prior coloured by its
    decision, the first (the thesis's priors) as a line across the panel; a flip drawn as a cross.
    Each item: ``label`` and ``rows`` (the results.json ``thesis.prior_sensitivity``, or None)."""
    return _png(_prior_sensitivity_figure(items))


@_styled
def _prior_sensitivity_figure(items: Sequence[dict[str, Any]]) -> Figure:
    titles = [it["label"] for it in items]
    markers = {**{dec: Patch(color=colour) for dec, colour in DECISION_COLOURS.items()},
               "thesis's priors": Line2D([], [], color="black", lw=1.0, ls="--"),
               "decision flips": Line2D([], [], ls="", marker="x", color="black", ms=6)}
    g = _grid(titles, key=list(markers), xlabel="prior", ylabel="log10 B01")
    for ax, it in zip(g.axes, items, strict=False):
        rows = [r for r in (it.get("rows") or []) if r.get("log10_bf01") is not None]
        if not rows:
            _no_data(ax, "no prior sensitivity")
            continue
        x = np.arange(len(rows))
        y = np.array([r["log10_bf01"] for r in rows], float)
        ax.axhline(y[0], color="black", lw=1.0, ls="--")
        ax.axhline(0, color="0.6", lw=0.6)
        for xi, yi, r in zip(x, y, rows, strict=True):
            ax.scatter([xi], [yi], s=26, color=DECISION_COLOURS.get(r.get("decision"), "0.5"), zorder=3,
                       marker="x" if r.get("flips") else "o")
        ax.set_yscale("symlog", linthresh=1.0)
        lo, hi = min(float(y.min()), 0.0), max(float(y.max()), 0.0)
        ax.yaxis.set_major_locator(ticker.FixedLocator(symlog_ticks(lo, hi)))
        ax.yaxis.set_major_formatter(_COMPACT)
        ax.yaxis.set_minor_locator(ticker.NullLocator())
        ax.set_xticks(x)
        ax.set_xticklabels([str(i + 1) for i in x])
        ax.set_xlim(-0.5, len(rows) - 0.5)
    g.key(markers)
    return g.fig
