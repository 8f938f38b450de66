"""Tests of the publication figures (trident_cli/figures.py, issue 11 section 2).

The runs are short simulations (a few cycles) built with the simulator directly, so the file stays fast.
What is checked, each against the run itself rather than against the drawing code:

* every paper figure is written in every format (png, svg, pdf), atomically;
* the drawn data are the run's arrays: read back from the figure's artists (Line2D.get_xydata,
  Polygon.get_xy), compared with ``times``/``states``/``poincare`` and with
  :func:`trident_cli.model.geometry.world_points` for the robot drawn to scale;
* top views are to scale (one length unit spans as many pixels in x as in y);
* a reduced image of every PNG is not blank;
* without matplotlib the functions raise :class:`FiguresUnavailable` naming the extra to install.
"""

from __future__ import annotations

import io
import subprocess
import sys
from xml.etree import ElementTree

import numpy as np
import pytest
from env_helpers import HANG_GUARD

pytest.importorskip("matplotlib", reason='matplotlib is not installed: pip install ".[figures]"')

from trident_cli.app.paper_figures import PAPER_FIGURES, write_paper_figures
from trident_cli.dynamics.simulate import simulate
from trident_cli.model.gait import Gait, Kappa
from trident_cli.model.geometry import PAPER_GEOMETRY, Geometry, world_points
from trident_cli.viz import figures
from trident_cli.viz.trace import RecordingData, cycle_start_times

PAPER_XI0 = np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
PAPER_GAIT = Gait([0.0, -0.69, 0.0], [0.49, 0.0, 0.49], 0.2, 1.0)  # eq. (26) with the eps of (14)
FIG5_XI0 = np.array([0.0, 0.0, 0.0, 2.0, 0.5, -1.5, 0.0, 0.0, 0.0])
RESHAPE_XI0 = np.array([-0.7, -1.0, -0.8, 2.2, 2.3, 2.2, 0.0, 0.0, 0.0])
#: stand-ins for the marks a caller computes (the drawing must show whatever it is given)
EQUILIBRIUM = np.array([np.pi / 3, 0.0, -np.pi / 3])
EXACT_HINGE = np.array([1.03, 0.28, -1.01])


def _data(name: str, geom: Geometry, res, case: int, **kw) -> RecordingData:
    return RecordingData(
        name=name,
        geometry=geom,
        case=case,
        times=res.t,
        states=res.xi,
        inputs=res.u,
        poincare=res.poincare,
        status=res.status,
        message=res.message,
        **kw,
    )


@pytest.fixture(scope="module")
def runs() -> dict[str, RecordingData]:
    """Short versions of the runs ``trident figures`` draws (the keys of :func:`write_paper_figures`)."""
    g = PAPER_GEOMETRY
    lit = simulate(g, PAPER_XI0, PAPER_GAIT, 4, 2, samples_per_cycle=16)
    # a "centred" run: the first cycle plays the part of the lead-in before the Poincare samples start
    cen = _data("centred", g, lit, 2, hinge_fixed_point=EXACT_HINGE - 0.05)
    ct = cycle_start_times(lit.t, lit.xi, lit.poincare)
    cen.poincare, cen.cycle_times = lit.poincare[1:], ct[1:]
    fig5 = simulate(g, FIG5_XI0, Gait.from_kappa(Kappa(0.5, 0.0, 0.0), 0.1), 5, 1, samples_per_cycle=16)
    # Procedure 2's shape: two phases of different gaits (what matters here is the phases and the switch)
    a = Gait.from_kappa(Kappa(0.3, -0.2, 0.1), 0.1)
    b = Gait.from_kappa(Kappa(-0.2, 0.3, 0.2), 0.1)
    p2 = simulate(g, RESHAPE_XI0, [a, a, b, b, b], 5, 1, samples_per_cycle=16)
    ex = simulate(g, RESHAPE_XI0, [b, a, b], 3, 1, samples_per_cycle=16)
    return {
        "fig3": cen,
        "fig3_literal": _data("literal", g, lit, 2, hinge_fixed_point=EXACT_HINGE),
        "fig5": _data("fig5", g, fig5, 1, phases=[(0, "open loop")]),
        "fig6_paper": _data("paper", g, p2, 1, phases=[(0, "M1 approach"), (2, "M2 transfer")]),
        "fig6_exact": _data("exact", g, ex, 1, phases=[(0, "exact")]),
    }


MARKS = {
    "fig3": {"equilibrium": EQUILIBRIUM},
    "fig3_literal": figures.Marks(equilibrium=EQUILIBRIUM),
    "fig6_paper": {"target": np.zeros(6), "hinge_vicinity": -2.7},
    "fig6_exact": {"target": np.zeros(6)},
}


def _lines(fig) -> dict:
    """Every Line2D of the figure by gid."""
    out = {}
    for ax in fig.axes:
        for ln in ax.get_lines():
            if ln.get_gid():
                assert ln.get_gid() not in out, f"duplicate gid {ln.get_gid()}"
                out[ln.get_gid()] = ln
    return out


def _patches(fig) -> dict:
    return {p.get_gid(): p for ax in fig.axes for p in ax.patches if p.get_gid()}


def _not_blank(png: bytes) -> None:
    """Reduce the image to 48 x 48 grey levels: it must have ink (not one colour) spread over it."""
    from PIL import Image

    im = np.asarray(Image.open(io.BytesIO(png)).convert("L").resize((48, 48), Image.Resampling.BOX), dtype=float)
    ink = im < 245
    assert im.std() > 5.0, "the image is (nearly) one colour"
    assert 0.02 < ink.mean() < 0.9, f"ink covers {ink.mean():.3f} of the reduced image"
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    assert np.ptp(rows) > 24 and np.ptp(cols) > 24, "the ink sits in a small corner only"


# ---------------------------------------------------------------------------------------------------
# every figure, every format


@pytest.mark.parametrize("fmt", figures.FORMATS)
def test_every_paper_figure_in_every_format(runs, tmp_path, fmt):
    paths = write_paper_figures(runs, tmp_path / "out", fmt, marks=MARKS, dpi=60)
    assert [p.name for p in paths] == [f"{f}.{fmt}" for f in PAPER_FIGURES]
    for p in paths:
        raw = p.read_bytes()
        if fmt == "png":
            assert raw.startswith(b"\x89PNG\r\n\x1a\n")
            _not_blank(raw)
        elif fmt == "svg":
            text = raw.decode()
            root = ElementTree.fromstring(raw)  # well-formed
            assert root.tag.endswith("svg") and "<path" in text
            ids = [el.get("id") for el in root.iter() if el.get("id")]
            assert len(ids) == len(set(ids)), "duplicate element ids"
        else:
            assert raw.startswith(b"%PDF-") and raw.rstrip().endswith(b"%%EOF")
    assert sorted(q.name for q in (tmp_path / "out").iterdir()) == sorted(p.name for p in paths)  # no temp files
    # reproducible: the same figure gives the same file
    again = figures.save_figure(figures.draw_postures(runs["fig6_paper"]), tmp_path / f"again.{fmt}", dpi=60)
    assert (
        again.read_bytes()
        == figures.save_figure(
            figures.draw_postures(runs["fig6_paper"]), tmp_path / f"again2.{fmt}", dpi=60
        ).read_bytes()
    )
    if fmt == "svg":
        # the gids become element ids: the data series can be found in the file
        assert 'id="a-phi_12"' in (tmp_path / "out" / "fig3.svg").read_text()
        assert 'id="path"' in (tmp_path / "out" / "fig4.svg").read_text()


def test_only_and_bad_requests(runs, tmp_path):
    assert [p.name for p in write_paper_figures(runs, tmp_path, "png", only=["fig8", "fig5"], dpi=40)] == [
        "fig5.png",
        "fig8.png",
    ]
    assert [p.name for p in write_paper_figures(runs, tmp_path, "png", only="fig5, fig3", dpi=40)] == [
        "fig3.png",
        "fig5.png",
    ]
    with pytest.raises(ValueError, match="fig9"):
        write_paper_figures(runs, tmp_path, "png", only=["fig9"])
    with pytest.raises(ValueError, match="no figures"):
        write_paper_figures(runs, tmp_path, "png", only=[])
    with pytest.raises(ValueError, match="format"):
        write_paper_figures(runs, tmp_path, "jpeg")
    # a missing run is named with its scenario, before anything is written
    out = tmp_path / "none"
    with pytest.raises(ValueError, match=r"fig6_paper.*paper_fig6_8_reshape\.toml"):
        write_paper_figures({"fig3": runs["fig3"]}, out, "png")
    assert not out.exists()
    with pytest.raises(ValueError, match="unknown marks"):
        write_paper_figures(runs, tmp_path, "png", only=["fig3"], marks={"fig3": {"equilibria": 1}})
    # the optional comparison runs may be left out: the figure is drawn without that column
    lone = {"fig3": runs["fig3"], "fig6_paper": runs["fig6_paper"]}
    assert len(write_paper_figures(lone, tmp_path / "lone", "png", only="fig3,fig6", dpi=40)) == 2


def test_save_is_atomic(runs, tmp_path):
    fig = figures.draw_hinges(runs["fig5"])
    path = tmp_path / "h.png"
    path.write_bytes(b"old figure")

    def broken(fh, **kw):
        fh.write(b"half a figure")
        raise RuntimeError("disk full")

    fig.savefig = broken
    with pytest.raises(RuntimeError, match="disk full"):
        figures.save_figure(fig, path)
    assert path.read_bytes() == b"old figure"
    assert [q.name for q in tmp_path.iterdir()] == ["h.png"]
    fig = figures.draw_hinges(runs["fig5"])
    assert figures.save_figure(fig, path, dpi=40) == path  # the format from the suffix
    assert path.read_bytes().startswith(b"\x89PNG")
    with pytest.raises(ValueError, match="format"):
        figures.save_figure(fig, tmp_path / "h.gif")


# ---------------------------------------------------------------------------------------------------
# the drawn data are the run's data


def test_translation_draws_the_run(runs):
    cen, lit = runs["fig3"], runs["fig3_literal"]
    fig = figures.draw_translation_columns(
        [figures.TranslationColumn(cen, EQUILIBRIUM), figures.TranslationColumn(lit, None, EXACT_HINGE + 1.0)]
    )
    L = _lines(fig)
    for tag, d in (("a", cen), ("b", lit)):
        n = d.geometry.n_shape
        for k, name in enumerate(["phi_11", "phi_21", "phi_31", "phi_12", "phi_22", "phi_32", "x", "y", "theta0"]):
            assert np.array_equal(L[f"{tag}-{name}"].get_xydata(), np.column_stack([d.times, d.states[:, k]]))
        ct = d.cycle_times if d.cycle_times is not None else cycle_start_times(d.times, d.states, d.poincare)
        for k in range(3, n):
            name = f"phi_{k - 2}2"
            assert np.array_equal(L[f"{tag}-poincare-{name}"].get_xydata(), np.column_stack([ct, d.poincare[:, k]]))
    # the marks: phi_.2* where given; the exact orbit from the data unless overridden
    assert [L[f"a-equilibrium-{h}"].get_ydata()[0] for h in range(3)] == list(EQUILIBRIUM)
    assert "b-equilibrium-0" not in L
    assert [L[f"a-exact-{h}"].get_ydata()[0] for h in range(3)] == list(cen.hinge_fixed_point)
    assert [L[f"b-exact-{h}"].get_ydata()[0] for h in range(3)] == list(EXACT_HINGE + 1.0)
    # the paper's names in the legends (mathtext), units on the axes
    labels = {t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()}
    assert {
        r"$\varphi_{11}$",
        r"$\varphi_{32}$",
        r"$x$",
        r"$\theta_0$",
        r"$\varphi_{\cdot 2}^{*}$ (first order)",
    } <= labels
    ylabels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
    assert all("[" in y and "]" in y for y in ylabels) and len(ylabels) == 4
    assert all(ax.get_xlabel() == r"time $t$ [s]" for ax in fig.axes if ax.get_xlabel())
    # the lead-in (before the first Poincare sample) is shaded in the centred column only
    spans = [p for ax in fig.axes for p in ax.patches if "lead-in" in (p.get_gid() or "")]
    assert sorted(p.get_gid() for p in spans) == [f"a-lead-in-{r}" for r in range(4)]
    x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert (x0, x1) == (cen.times[0], cen.cycle_times[0])


def test_translation_any_robot():
    """Any run: three links per branch (the outer joints join the hinge panel), or one (no hinge panel)."""
    for N in (1, 3):
        g = Geometry(links_per_branch=N)
        xi0 = np.concatenate([[np.pi / 2, 0.0, -np.pi / 2], np.full(3 * (N - 1), 0.2), np.zeros(3)])
        res = simulate(g, xi0, PAPER_GAIT, 2, 2, samples_per_cycle=8)
        d = _data(f"N{N}", g, res, 2)
        L = _lines(figures.draw_translation(d))
        joints = [f"a-phi_{i}{j}" for j in range(1, N + 1) for i in (1, 2, 3)]
        assert sorted(k for k in L if k.startswith("a-phi_")) == sorted(joints)
        for k, name in enumerate(joints):
            assert np.array_equal(L[name].get_ydata(), res.xi[:, k])
        if N == 1:
            with pytest.raises(ValueError, match="no hinges"):
                figures.draw_hinges(d)


def _units_per_pixel(ax) -> tuple[float, float]:
    ax.figure.canvas.draw()
    (x0, y0), (x1, y1) = ax.transData.transform([[0.0, 0.0], [1.0, 1.0]])
    return x1 - x0, y1 - y0


def test_top_view_draws_the_robot_to_scale(runs):
    d = runs["fig3_literal"]
    g, P, X = d.geometry, d.poincare, d.states
    fig = figures.draw_top_view(d, every=3)
    L, Pt = _lines(fig), _patches(fig)
    assert np.array_equal(L["path"].get_xydata(), X[:, g.ix : g.ix + 2])
    # robots at k = 0, 3 and the end (k = 4); each as world_points places it
    drawn = [P[0], P[3], X[-1]]
    assert not any(k.startswith("robot3") for k in L)
    for c, xi in enumerate(drawn):
        wp = world_points(g, xi)
        assert np.allclose(Pt[f"robot{c}-body"].get_xy()[:3], wp["vertices"], rtol=0, atol=1e-12)
        for i in range(3):
            assert np.array_equal(L[f"robot{c}-branch{i + 1}"].get_xydata(), wp["joints"][i])
            for j in range(g.N):
                w = L[f"robot{c}-wheel{i + 1}{j + 1}"].get_xydata()
                assert np.allclose(w.mean(axis=0), wp["wheels"][i, j], atol=1e-12)
                dx, dy = w[1] - w[0]
                assert abs(np.sin(np.arctan2(dy, dx) - wp["headings"][i, j])) < 1e-12  # along its link
        assert np.array_equal(L[f"robot{c}-P"].get_xydata()[0], xi[g.ix : g.ix + 2])
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    sx, sy = _units_per_pixel(ax)
    assert sx == pytest.approx(sy, rel=1e-6)
    # the whole robot is inside the view
    (xa, xb), (ya, yb) = ax.get_xlim(), ax.get_ylim()
    for xi in drawn:
        J = world_points(g, xi)["joints"].reshape(-1, 2)
        assert np.all((J[:, 0] > xa) & (J[:, 0] < xb) & (J[:, 1] > ya) & (J[:, 1] < yb))
    # the default draws about six robots (here every cycle); a goal is marked (also in the time responses)
    d.goal = np.array([-0.5, 0.1, 0.2])
    try:
        L = _lines(figures.draw_top_view(d))
        assert np.array_equal(L["goal"].get_xydata()[0], d.goal[:2])
        L = _lines(figures.draw_translation(d))
        assert [L[f"a-goal-{c}"].get_ydata()[0] for c in ("x", "y", "theta0")] == list(d.goal)
    finally:
        d.goal = None
    assert {f"robot{c}-body" for c in range(5)} <= set(_patches(figures.draw_top_view(d)))
    with pytest.raises(ValueError, match="every"):
        figures.draw_top_view(d, every=0)


def test_postures_draw_the_first_and_last_state(runs):
    d = runs["fig6_paper"]
    g, X = d.geometry, d.states
    target = np.array([0.1, 0.0, -0.1, 0.3, 0.0, 0.0])
    fig = figures.draw_postures(d, target=target)
    L, Pt = _lines(fig), _patches(fig)
    ghost = np.concatenate([target, X[0, g.n_shape :]])
    for name, xi in (("initial", X[0]), ("final", X[-1]), ("target", ghost)):
        wp = world_points(g, xi)
        assert np.allclose(Pt[f"{name}-body"].get_xy()[:3], wp["vertices"], atol=1e-12)
        for i in range(3):
            assert np.array_equal(L[f"{name}-branch{i + 1}"].get_xydata(), wp["joints"][i])
    a, b = fig.axes[:2]
    assert a.get_xlim() == b.get_xlim() and a.get_ylim() == b.get_ylim()
    for ax in (a, b):
        sx, sy = _units_per_pixel(ax)
        assert sx == pytest.approx(sy, rel=1e-6)


def test_hinges_draw_the_run(runs):
    d = runs["fig5"]
    fig = figures.draw_hinges(d, reference=-np.pi, equilibrium=[-3.0, -3.0, -3.0])
    L = _lines(fig)
    ct = cycle_start_times(d.times, d.states, d.poincare)
    for k in range(3, 6):
        name = f"phi_{k - 2}2"
        assert np.array_equal(L[name].get_xydata(), np.column_stack([d.times, d.states[:, k]]))
        assert np.array_equal(
            L[f"distance-{name}"].get_xydata(), np.column_stack([ct, np.abs(d.poincare[:, k] + np.pi)])
        )
    assert L["reference"].get_ydata()[0] == -np.pi
    assert L["equilibrium-1"].get_ydata()[0] == -3.0
    assert fig.axes[1].get_yscale() == "log"
    assert fig.axes[1].get_ylabel() == r"$|\varphi_{i2}(kT) + \pi|$ [rad]"
    assert len(figures.draw_hinges(d).axes) == 1  # no reference: one panel


def test_reshape_phases_windows_and_switch(runs):
    p, e = runs["fig6_paper"], runs["fig6_exact"]
    ct = cycle_start_times(p.times, p.states, p.poincare)
    t_switch = ct[2]
    for phase, (lo, hi) in ((0, (ct[0], t_switch)), ("M2 transfer", (t_switch, p.times[-1])), (None, (0, np.inf))):
        fig = figures.draw_reshape(p, e, phase=phase, target=np.zeros(6), hinge_vicinity=-2.7)
        L = _lines(fig)
        mask = (p.times >= lo) & (p.times <= hi)
        for k in range(6):
            name = f"phi_{k % 3 + 1}{k // 3 + 1}"
            assert np.array_equal(L[f"a-{name}"].get_xydata(), np.column_stack([p.times[mask], p.states[mask, k]]))
            assert np.array_equal(L[f"b-{name}"].get_xydata(), np.column_stack([e.times, e.states[:, k]]))
        # the switch, at the start of cycle 2, in both rows; phi_.2^# and phi^ref (shared values, one line)
        assert L["roots-switch-1"].get_xdata()[0] == L["hinges-switch-1"].get_xdata()[0] == t_switch
        assert L["a-vicinity-3-4-5"].get_ydata()[0] == -2.7
        assert L["a-target-0-1-2"].get_ydata()[0] == 0.0 and L["b-target-3-4-5"].get_ydata()[0] == 0.0
        ax = fig.axes[0]
        assert ax.get_xlim()[0] < L["a-phi_11"].get_xdata()[0] and ax.get_xlim()[1] > L["a-phi_11"].get_xdata()[-1]
    # one column without the exact run; per-branch marks keep their branch's colour
    fig = figures.draw_reshape(p, target=[0.1, 0.2, 0.3, 0, 0, 0])
    L = _lines(fig)
    assert not any(k.startswith("b-") for k in L)
    assert [L[f"a-target-{k}"].get_ydata()[0] for k in range(3)] == [0.1, 0.2, 0.3]
    for bad in (2, "Step 5"):
        with pytest.raises(ValueError, match="phase"):
            figures.draw_reshape(p, phase=bad)


def test_draw_run_picks_the_figure(runs):
    assert "a-x" in _lines(figures.draw_run(runs["fig3_literal"]))
    L = _lines(figures.draw_run(runs["fig6_paper"], {"target": np.zeros(6)}))
    assert "roots-switch-1" in L and "a-target-0-1-2" in L and "a-x" not in L
    assert "a-phi_12" in _lines(figures.draw_run(runs["fig5"]))


def test_no_figure_leaks_into_pyplot(runs):
    figures.draw_top_view(runs["fig3"])
    if "matplotlib.pyplot" in sys.modules:  # imported by someone else: then no figure of ours is in it
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []


# ---------------------------------------------------------------------------------------------------
# without matplotlib


def test_missing_matplotlib_is_a_clear_error(runs, monkeypatch):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.setitem(sys.modules, name, None)  # None in sys.modules: "import" raises ImportError
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    for call in (
        lambda: figures.draw_translation(runs["fig3"]),
        lambda: figures.draw_postures(runs["fig6_paper"]),
        lambda: write_paper_figures(runs, "/nonexistent/never", "png"),
    ):
        with pytest.raises(figures.FiguresUnavailable, match=r"pip install 'trident\[figures\]'"):
            call()


def test_module_imports_without_matplotlib():
    """The module itself never needs matplotlib: only drawing does (the extra stays optional)."""
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "import trident_cli.viz.figures as f\n"
        "try:\n    f._mpl()\nexcept f.FiguresUnavailable as e:\n    print('ok', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG_GUARD, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok") and "trident[figures]" in out.stdout
