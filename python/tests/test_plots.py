"""tillsim.plots: the figures are written (PNG and PDF) from synthetic snapshots."""
import numpy as np

from synthetic import lattice
from tillsim import plots


def _run(fluid=True, n=4, G=0.0):
    out = []
    for i in range(n):
        s = lattice(n=(4, 8, 5), fluid=(4, 4, 5) if fluid else None, t=0.5 * i)
        y = s["grains/x"][:, 1]
        s["grains/velocity"][:, 0] = np.where(y > 0.08, 0.01, 0.0) * s["grains/x"][:, 2] / 0.1 * (1 + G * i)
        s["walls/top/force"] = np.float64(10.0)
        top = s["grains/x"][:, 2] > 0.08
        s["grains/flags"][top] = 2
        s["grains/force"][top, 0] = -0.1
        if fluid:
            s["fluid/gradient"] = np.array([-G, 0.0])
        out.append(s)
    return out


def _check(paths, formats=(".png", ".pdf")):
    assert [p[-4:] for p in paths] == list(formats)
    for p in paths:
        with open(p, "rb") as f:
            head = f.read(8)
        assert head.startswith(b"\x89PNG") or head.startswith(b"%PDF")


def test_figures(tmp_path, monkeypatch):
    _check(plots.fig2_shear_margin(_run(), 0.01, tmp_path / "f" / "fig2", y_discontinuity=[0.04, 0.12]))
    monkeypatch.setattr(plots, "FORMATS", ("png",))  # PDF output checked once above: faster
    _check(plots.fig2_shear_margin(_run(fluid=False), 0.01, tmp_path / "fig2-nofluid"), (".png",))
    png = (".png",)
    _check(plots.fig3_velocity_ratio({0.0: _run(), -500.0: _run(G=0.5)}, 0.01, tmp_path / "fig3",
                                     y_range=(0.08, 0.16), bins=5), png)
    _check(plots.stress_strain(_run(), 0.01, tmp_path / "ss", width=0.08), png)
    _check(plots.porosity_time({"a": _run(), "b": _run(fluid=False)}, tmp_path / "pt"), png)
    _check(plots.profiles_with_depth(_run()[0], tmp_path / "prof.png", v_sh=0.01, bins=5), png)


def test_fig3_titles_read_g_over_gc_and_never_minus_zero(tmp_path, monkeypatch):
    figs = []
    monkeypatch.setattr(plots, "save", lambda fig, path, formats=None: figs.append(fig) or [])
    runs = {-0.0: _run(G=0.0), -3924.0: _run(G=1.0)}
    plots.fig3_velocity_ratio(runs, 0.01, tmp_path / "f3", bins=5)
    titles = [a.get_title() for a in figs[0].axes if a.get_title()]
    assert titles == ["dp/dx = 0 Pa/m", "dp/dx = -3.92e+03 Pa/m"]
    plots.fig3_velocity_ratio(runs, 0.01, tmp_path / "f3", bins=5, g_c=7848.0)
    titles = [a.get_title() for a in figs[1].axes if a.get_title()]
    assert titles == ["G/G_c = 0 (dp/dx = 0 Pa/m)", "G/G_c = 0.5 (dp/dx = -3.92e+03 Pa/m)"]
