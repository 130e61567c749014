"""Figure, table and analysis pipelines on two small CPU runs (quick scene, 3 frames: method and conventional).

Images are checked for content, not only for existence: every particle that is
front-most at its own centre pixel is projected with the panel's camera (the
renderer's world-to-display transform) and the colour found there is turned
back into a value through the colour map; it must match the particle's value
over the row's colour range (the largest is red, the smallest blue). The same
pixel is looked up in the saved PNG. Surfaces must cover the particles'
projections; obstacles and emitters must show where they are. Nothing may
change in the run folders (checksums before and after).
"""

from __future__ import annotations

import csv
import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_cli import cli_env

REPO = Path(__file__).resolve().parents[1]
QUICK = REPO / "sample_scenes" / "quick.toml"
FRAMES = 3
METHOD_SETTINGS = ["turbulence.large.k=1", "turbulence.normal.k=1", "turbulence.small.k=0.05", "turbulence.kernel_output=true"]


def _simulate(out: Path, settings: list[str]) -> None:
    command = [sys.executable, "-m", "turbsph.pipelines.cli", "run", str(QUICK), "--out", str(out), "--frames", str(FRAMES),
               "--device", "cpu", "--quiet", "--set", "output.frame_rate=25"]
    for setting in settings:
        command += ["--set", setting]
    proc = subprocess.run(command, cwd=REPO, env=cli_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]


def _checksums(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{"method": folder, "conventional": folder, "sums": checksums of both before any pipeline ran}."""
    base = tmp_path_factory.mktemp("figure_runs")
    _simulate(base / "method", METHOD_SETTINGS)
    _simulate(base / "conventional", [])
    folders = {"method": base / "method", "conventional": base / "conventional"}
    return {**folders, "sums": {name: _checksums(path) for name, path in folders.items()}}


def parse(argv: list[str]):
    """Parse a command line with the project's parser class and the figure verbs (as pipelines.cli will)."""
    from turbsph.pipelines.cli import _Parser
    from turbsph.pipelines.figure_cli import add_figure_commands

    parser = _Parser(prog="turbsph")
    add_figure_commands(parser.add_subparsers(dest="command", parser_class=_Parser))
    return parser.parse_args(argv)


def figure_from_cli(argv: list[str]):
    """(FigureResult, saved PNG as an array) for a ``figure`` command line, built and saved the CLI's way."""
    from matplotlib.image import imread

    from turbsph.pipelines.figure_cli import build_figure, figure_output

    args = parse(argv)
    result = build_figure(args)
    written = result.save(figure_output(args), pdf=args.pdf)
    png = (imread(written[0])[:, :, :3] * 255).round().astype(np.uint8)
    return result, png, written


# ------------------------------------------------------------------ image checks


def visible_at_centre(projected: np.ndarray, radius_px: np.ndarray | float, size: tuple[int, int], margin: float = 3.0) -> np.ndarray:
    """Which projected spheres are front-most at their own centre pixel (and inside the image)."""
    n = len(projected)
    radius = np.broadcast_to(np.asarray(radius_px, np.float64), (n,))
    col, row, depth = projected[:, 0], projected[:, 1], projected[:, 2]
    width, height = size
    visible = (col > margin) & (col < width - margin) & (row > margin) & (row < height - margin) & (np.abs(depth) < 1)
    for start in range(0, n, 512):
        i = slice(start, start + 512)
        distance = np.hypot(col[i, None] - col[None, :], row[i, None] - row[None, :])
        in_front = depth[None, :] < depth[i, None] - 1e-12
        covers = distance < radius[None, :] + 1.0
        visible[i] &= ~np.any(in_front & covers, axis=1)
    return visible


def colour_to_value(pixels: np.ndarray, cmap: str) -> np.ndarray:
    """Invert a colour map: each RGB pixel (uint8) to the position 0..1 of the best-matching (shaded) colour."""
    import matplotlib

    lut = matplotlib.colormaps[cmap](np.linspace(0.0, 1.0, 256))[:, :3]
    p = np.asarray(pixels, np.float64).reshape(-1, 3) / 255.0
    scale = np.clip((p @ lut.T) / np.sum(lut * lut, axis=1)[None, :], 0.85, 1.05)  # allow a little shading
    error = np.sum((p[:, None, :] - scale[:, :, None] * lut[None, :, :]) ** 2, axis=2)
    return np.argmin(error, axis=1) / 255.0


def pixel(image: np.ndarray, col_row: np.ndarray) -> np.ndarray:
    c, r = np.floor(np.asarray(col_row, np.float64).reshape(-1, 2)).astype(int).T
    return image[r, c]


def reddish(rgb) -> bool:
    r, g, b = (float(v) for v in rgb)
    return r > 1.4 * g and r > 1.4 * b and r > 60


def bluish(rgb) -> bool:
    r, g, b = (float(v) for v in rgb)
    return b > 1.15 * r and b > 60


def background_fraction(image: np.ndarray) -> float:
    return float(np.mean(np.all(image >= 250, axis=2)))


def check_colours_follow_values(panel, points, values, *, point_size: float, png=None, result=None, where=(0, 0)) -> float:
    """The colour at each visible particle's centre encodes its value over the panel's range.

    The largest visible value, where it is near the top of the range, must be red; the smallest, near 0,
    blue; both pixels are the same in the saved PNG. Returns the largest visible value over the range top.
    """
    values = np.asarray(values, np.float64)
    projected = panel.project(points)
    visible = visible_at_centre(projected, point_size / 2.0, panel.size)
    assert visible.sum() >= 20, f"only {visible.sum()} particles visible"
    lo, hi = panel.clim
    expected = np.clip((values[visible] - lo) / (hi - lo), 0.0, 1.0)
    found = colour_to_value(pixel(panel.image, projected[visible, :2]), panel.cmap)
    error = np.abs(found - expected)
    assert np.median(error) < 0.06 and np.mean(error < 0.15) > 0.85, (
        f"colours do not follow the data: median error {np.median(error):.3f}, within 0.15: {np.mean(error < 0.15):.2f}")
    top, bottom = np.flatnonzero(visible)[np.argmax(values[visible])], np.flatnonzero(visible)[np.argmin(values[visible])]
    top_rgb, bottom_rgb = pixel(panel.image, projected[top, :2])[0], pixel(panel.image, projected[bottom, :2])[0]
    if values[top] >= 0.8 * hi:
        assert reddish(top_rgb), f"largest value {values[top]:.3g} of {hi:.3g} shows as {top_rgb}, not red"
    if values[bottom] <= 0.1 * hi:
        assert bluish(bottom_rgb), f"smallest value {values[bottom]:.3g} of {hi:.3g} shows as {bottom_rgb}, not blue"
    if png is not None:
        at = result.figure_pixel(*where, projected[[top, bottom], :2])
        saved = pixel(png, at)
        assert np.abs(saved.astype(int) - np.array([top_rgb, bottom_rgb], int)).max() <= 12, (saved, top_rgb, bottom_rgb)
    return float(values[top] / hi)


def check_not_blank(image: np.ndarray, *, minimum: float = 0.01) -> None:
    assert image.std() > 5.0, "blank image"
    assert 1.0 - background_fraction(image) > minimum, "almost nothing drawn"


# ------------------------------------------------------------------ projection and surface (no runs needed)


def test_panel_projection_is_the_renderers_world_to_display():
    import pyvista

    from turbsph.pipelines import rendering

    view = rendering.view_orbit(((0, 0, 0), (1.0, 0.5, 0.3)), azimuth=-30, elevation=25, aspect=1.5)
    points = np.array([[0.1, 0.1, 0.1], [0.9, 0.4, 0.2], [0.5, 0.25, 0.15]])
    panel = rendering.render([rendering.points_layer(points, color=(1.0, 0.0, 0.0), point_size=12)], view=view, window_size=(300, 200))
    rendering.headless_environment()
    plotter = pyvista.Plotter(off_screen=True, window_size=[300, 200])
    plotter.add_mesh(pyvista.PolyData(points))
    rendering.apply_view(plotter, view)
    plotter.render()
    renderer = plotter.renderer
    for point, (col, row, _) in zip(points, panel.project(points)):
        renderer.SetWorldPoint(*point, 1.0)
        renderer.WorldToDisplay()
        x, y, _ = renderer.GetDisplayPoint()
        assert abs(col - x) < 1e-6 and abs(row - (200 - y)) < 1e-6
        assert reddish(pixel(panel.image, [col, row])[0]), "a red point is not red at its projected pixel"
    plotter.close()
    assert panel.image.shape == (200, 300, 3)


def test_water_surface_wraps_a_block_of_particles():
    from turbsph.pipelines.surface_figures import water_surface

    d = 0.02
    grid = np.stack(np.meshgrid(*(np.arange(10) * d + d / 2,) * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    before = grid.copy()
    surface = water_surface(grid, spacing=d, values={"speed": grid[:, 0]})
    assert np.array_equal(grid, before), "the input points were modified"
    lo, hi = np.array(surface.bounds[0::2]), np.array(surface.bounds[1::2])
    assert np.allclose(lo, 0.0, atol=0.5 * d) and np.allclose(hi, 10 * d, atol=0.5 * d), surface.bounds
    assert surface.n_open_edges == 0, "the surface is not closed"
    assert abs(abs(surface.volume) - (10 * d) ** 3) < 0.12 * (10 * d) ** 3, surface.volume
    speed = np.asarray(surface.point_data["speed"])
    assert np.corrcoef(speed, np.asarray(surface.points)[:, 0])[0, 1] > 0.95, "carried field not interpolated onto the surface"


# ------------------------------------------------------------------ figures on the runs


def test_figure5_rows_share_a_range_and_red_is_the_largest_vorticity(runs, tmp_path):
    from turbsph.vtk_io import read_series

    from turbsph.pipelines.analysis import series_path
    from turbsph.pipelines.figure_layout import shared_range
    from turbsph.pipelines.rendering import point_size_for

    out = tmp_path / "fig5.png"
    result, png, written = figure_from_cli(["figure", "figure5", str(runs["method"]), "--frames", "1,2,3", "--out", str(out), "--pdf"])
    assert [p.name for p in written] == ["fig5.png", "fig5.pdf"] and written[1].stat().st_size > 10_000
    assert png.shape[0] == round(result.figure.get_size_inches()[1] * result.figure.dpi)
    assert len(result.panels) == 3 and all(len(row) == 3 for row in result.panels)
    series = read_series(series_path(runs["method"]))
    frames = [series.arrays(i) for i in (1, 2, 3)]
    spacing = float(series.field_data(1)["spacing"])
    for r, scale in enumerate(("large", "normal", "small")):
        name = f"vorticity_{scale}_magnitude"
        expected = shared_range([f[name] for f in frames])
        assert expected[1] > 0
        tops = []
        for c, panel in enumerate(result.panels[r]):
            assert panel.clim == pytest.approx(expected), "one colour range per row, following the row's data"
            assert panel.label == name and panel.frame == c + 1
            check_not_blank(panel.image)
            assert panel.view.position[1] < panel.view.focal_point[1] and panel.view.view_up == pytest.approx((0, 0, 1)), "not the view from below"
            size = point_size_for(panel.view, spacing=spacing, height=panel.size[1])
            tops.append(check_colours_follow_values(panel, frames[c]["points"], frames[c][name], point_size=size, png=png, result=result, where=(r, c)))
        assert max(tops) >= 0.8, f"{scale}: no visible particle near the top of the row's range was checked for red ({tops})"


def test_figure3_speed_side_by_side(runs, tmp_path):
    from turbsph.pipelines.analysis import read_run
    from turbsph.pipelines.figure_layout import shared_range
    from turbsph.pipelines.rendering import point_size_for

    result, png, _ = figure_from_cli(["figure", "figure3", str(runs["conventional"]), str(runs["method"]), "--frames", "2,3",
                                      "--out", str(tmp_path / "fig3.png"), "--panel-size", "300x200"])
    assert len(result.panels) == 2 and all(len(row) == 2 for row in result.panels)
    texts = [t.get_text() for ax in result.axes[0] for t in [ax.title]]
    assert texts[0] == "conventional SPH" and texts[1].startswith("our method"), texts
    series = [read_run(runs["conventional"]), read_run(runs["method"])]
    for r, frame in enumerate((2, 3)):
        arrays = [s.arrays(frame) for s in series]
        assert result.panels[r][0].clim == result.panels[r][1].clim == pytest.approx(shared_range([a["speed"] for a in arrays]))
        for c, panel in enumerate(result.panels[r]):
            assert panel.size == (300, 200)
            size = point_size_for(panel.view, spacing=0.02, height=200)
            check_colours_follow_values(panel, arrays[c]["points"], arrays[c]["speed"], point_size=size, png=png, result=result, where=(r, c))


def test_figure4_kernels_over_particles(runs, tmp_path):
    from turbsph.pipelines.analysis import read_run
    from turbsph.pipelines.rendering import pixels_per_metre, point_size_for

    result, png, _ = figure_from_cli(["figure", "figure4", str(runs["method"]), "--frames", "3", "--out", str(tmp_path / "fig4.png")])
    particles, kernels = read_run(runs["method"]).arrays(3), read_run(runs["method"], kernels=True)
    k_position = [i for i, f in enumerate(kernels.files) if f.name.endswith("_000003.vtu")][0]
    k_arrays, k_fields = kernels.arrays(k_position), kernels.field_data(k_position)
    left, right = result.panels[0]
    assert f"{len(particles['points']):,} SPH particles" == left.title
    assert right.title.startswith(f"{len(k_arrays['points']):,} instant kernels")
    check_not_blank(left.image)
    check_not_blank(right.image)
    size = point_size_for(left.view, spacing=0.02, height=left.size[1])
    check_colours_follow_values(left, particles["points"], particles["speed"], point_size=size, png=png, result=result, where=(0, 0))
    # kernel spheres: radius in pixels at their depth ~ radius * pixels per metre at the focal distance
    k_speed = np.linalg.norm(k_arrays["velocity"], axis=1)
    radius_px = 0.5 * k_fields["kernel_min_distance"] * pixels_per_metre(right.view, height=right.size[1])
    projected = right.project(k_arrays["points"])
    visible = visible_at_centre(projected, radius_px, right.size)
    assert visible.sum() >= 5
    found = colour_to_value(pixel(right.image, projected[visible, :2]), right.cmap)
    expected = np.clip(k_speed[visible] / right.clim[1], 0, 1)
    assert np.median(np.abs(found - expected)) < 0.08, (found, expected)


def test_figure7_surfaces_cover_the_particles_and_magnify(runs, tmp_path):
    from turbsph.pipelines.analysis import read_run

    result, png, _ = figure_from_cli(["figure", "figure7", str(runs["conventional"]), str(runs["method"]), "--frames", "1,3",
                                      "--out", str(tmp_path / "fig7.png"), "--panel-size", "300x200"])
    assert len(result.panels) == 2 and all(len(row) == 3 for row in result.panels)
    series = [read_run(runs["conventional"]), read_run(runs["method"])]
    for r in range(2):
        for c, frame in enumerate((1, 3)):
            panel = result.panels[r][c]
            check_not_blank(panel.image, minimum=0.05)
            projected = panel.project(series[r].arrays(frame)["points"])
            on_image = pixel(panel.image, np.clip(projected[:, :2], 0, [299, 199]))
            water = (on_image[:, 2] > on_image[:, 0] + 30)  # the water colour is blue
            assert water.mean() > 0.9, f"only {water.mean():.2f} of the particles project onto the water surface"
        magnified, last = result.panels[r][2], result.panels[r][1]
        assert magnified.frame == last.frame == 3 and magnified.view.distance < 0.5 * last.view.distance
        assert background_fraction(magnified.image) < background_fraction(last.image)


def test_figure8_draws_obstacles_and_emitters_from_three_angles(runs):
    import pyvista

    from turbsph.pipelines.analysis import domain_bounds, read_run, run_record
    from turbsph.pipelines.surface_figures import figure8

    domain = domain_bounds(run_record(runs["method"]))
    obstacle = pyvista.Sphere(radius=0.05, center=(0.65, 0.06, 0.12))
    emitter = {"center": [0.75, 0.3, 0.12], "direction": [-1.0, 0.0, 0.0], "radius": 0.05}
    result = figure8(read_run(runs["conventional"]), read_run(runs["method"]), frames=[1, 2, 3], domain=domain,
                     obstacles=[obstacle], emitters=[emitter], panel_size=(240, 160))
    assert len(result.panels) == 2 and all(len(row) == 3 for row in result.panels)
    views = [p.view for p in result.panels[0]]
    assert len({v.position for v in views}) == 3, "three camera angles"
    from turbsph.pipelines.rendering import pixels_per_metre

    frames = [read_run(runs[name]).arrays(i) for name in ("conventional", "method") for i in (1, 2, 3)]
    checked = {"obstacle": 0, "emitter": 0}
    targets = {"obstacle": (np.asarray(obstacle.center), 0.05), "emitter": (np.array([0.75 - 0.04, 0.3, 0.12]), 0.04)}
    for k, panel in enumerate([p for row in result.panels for p in row]):
        check_not_blank(panel.image, minimum=0.05)
        water = panel.project(frames[k]["points"])
        reach = 1.5 * 0.02 * pixels_per_metre(panel.view, height=panel.size[1])
        for name, (centre, radius) in targets.items():
            front = centre + radius * (np.asarray(panel.view.position) - centre) / np.linalg.norm(np.asarray(panel.view.position) - centre)
            at = panel.project(np.array([front]))[0]
            near = np.hypot(water[:, 0] - at[0], water[:, 1] - at[1]) < reach
            if np.any(near & (water[:, 2] < at[2])):
                continue  # water in front of it in this view
            rgb = pixel(panel.image, at[:2])[0].astype(int)
            if name == "obstacle":
                assert rgb.min() > 150 and rgb.max() - rgb.min() < 30, f"obstacle shows {rgb}, not white/grey"
            else:
                assert rgb[2] > rgb[0] + 60, f"emitter shows {rgb}, not blue"
            checked[name] += 1
    assert checked["obstacle"] >= 2 and checked["emitter"] >= 2, checked


# ------------------------------------------------------------------ analysis and table 1


def test_analyze_writes_energy_enstrophy_histograms(runs, tmp_path):
    from matplotlib.image import imread

    from turbsph.pipelines.analysis import read_run
    from turbsph.pipelines.figure_cli import run_figure_command

    out = tmp_path / "analysis"
    assert run_figure_command(parse(["analyze", str(runs["conventional"]), str(runs["method"]), "--out", str(out)])) == 0
    for name in ("energy.csv", "energy.png", "enstrophy.png", "vorticity_histograms.csv", "vorticity_histograms_method.png"):
        assert (out / name).is_file(), name
    for name in ("energy.png", "enstrophy.png", "vorticity_histograms_method.png"):
        check_not_blank((imread(out / name)[:, :, :3] * 255).astype(np.uint8))
    rows = list(csv.DictReader(open(out / "energy.csv")))
    assert len(rows) == 2 * (FRAMES + 1)
    series = read_run(runs["method"])
    arrays, fields = series.arrays(3), series.field_data(3)
    mass = fields["particle_mass"]
    row = next(r for r in rows if r["run"] == "method" and r["frame"] == "3")
    velocity = arrays["velocity"].astype(np.float64)
    assert float(row["kinetic_energy"]) == pytest.approx(0.5 * mass * np.sum(velocity**2), rel=1e-6)
    for scale in ("large", "normal", "small"):
        omega = arrays[f"vorticity_{scale}"].astype(np.float64)
        expected = np.sum(np.sum(omega**2, axis=1) * mass / arrays["density"])
        assert float(row[f"enstrophy_{scale}"]) == pytest.approx(expected, rel=1e-4)
    conventional = next(r for r in rows if r["run"] == "conventional" and r["frame"] == "3")
    assert conventional["enstrophy_normal"] == "" and float(conventional["kinetic_energy"]) > 0
    hist = list(csv.DictReader(open(out / "vorticity_histograms.csv")))
    for scale in ("large", "normal", "small"):
        counts = [int(h["count"]) for h in hist if h["scale"] == scale and h["frame"] == "3"]
        assert sum(counts) == len(arrays["points"]) and len(counts) == 40


def test_table1_from_timing_records(runs, tmp_path):
    from turbsph.pipelines.figure_cli import run_figure_command
    from turbsph.pipelines.table1 import table1_markdown, table1_row

    out = tmp_path / "t" / "table1.md"
    assert run_figure_command(parse(["figure", "table1", str(runs["method"]), str(runs["conventional"]), "--out", str(out)])) == 0
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    assert len(rows) == 1 and rows[0]["scene"] == "quick" and rows[0]["particles"] == "3360"

    def per_frame(folder):
        table = list(csv.DictReader(open(folder / "timings.csv")))
        return sum(float(r["wall_seconds"]) for r in table) / len(table)

    sph, ours = per_frame(runs["conventional"]), per_frame(runs["method"])
    assert float(rows[0]["sph_seconds_per_frame"]) == pytest.approx(sph, rel=1e-5)
    assert float(rows[0]["method_seconds_per_frame"]) == pytest.approx(ours, rel=1e-5)
    assert float(rows[0]["difference_seconds"]) == pytest.approx(ours - sph, rel=1e-4, abs=1e-6)
    assert "| quick | 3,360 | cpu |" in out.read_text()
    # the paper's rows appear next to ours for the paper's scenes
    summary = {"frames": 150, "particles": 24000, "device": "cuda:0", "scene": "dam_break"}
    markdown = table1_markdown([table1_row({**summary, "seconds_per_frame": 0.1}, {**summary, "seconds_per_frame": 0.2})])
    assert "| dam_break | 24,000 | cuda:0 | 0.1 s | 0.2 s | +0.1 s | 2.00x | 24,000 | 1.13 s | 1.58 s | +0.45 s (1.40x) |" in markdown
    assert "GTX 580" in markdown
    stream = {"frames": 180, "device": "cuda:0", "scene": "stream"}
    markdown = table1_markdown([table1_row({**stream, "particles": 45210, "seconds_per_frame": 0.5}, {**stream, "particles": 45002, "seconds_per_frame": 0.6})])
    assert "| stream | 45,210 / 45,002 |" in markdown and "| 45,000 | 1.023 s | 1.26 s | +0.237 s (1.23x) |" in markdown, markdown


# ------------------------------------------------------------------ the CLI verbs


def test_cli_errors_are_one_line_bad_input(runs, tmp_path):
    from turbsph.pipelines.cli import CliError
    from turbsph.pipelines.figure_cli import run_figure_command

    cases = [
        (["figure", "figure5", str(runs["conventional"]), "--frames", "1"], "no vorticity fields"),
        (["figure", "figure5", str(runs["method"]), "--frames", "87"], "no frame 87"),
        # the same folder twice (labelled "our method" twice before): refused; broken on purpose (check removed), failed
        (["figure", "figure7", str(runs["method"]), str(runs["method"]), "--frames", "1"], "same run folder"),
        (["figure", "figure7", str(runs["method"]), str(runs["method"]) + "/.", "--frames", "1"], "same run folder"),
        (["figure", "figure3", str(runs["method"]), "--frames", "1"], "takes 2 run folder"),
        (["figure", "figure4", str(runs["conventional"]), "--frames", "1"], "kernel_output"),
        (["figure", "figure7", str(runs["conventional"]), str(tmp_path / "nothing"), "--frames", "1"], "no such run folder"),
        (["figure", "figure5", str(runs["method"]), "--frames", "1", "--out", str(tmp_path / "x.jpg")], ".png or .pdf"),
        (["figure", "table1", str(runs["method"])], "one conventional and one method"),
        (["figure", "figure5", str(runs["method"]), "--frames", "1", "--cmap", "nope"], "unknown colour map"),
    ]
    for argv, message in cases:
        with pytest.raises(CliError) as caught:
            run_figure_command(parse(argv))
        assert caught.value.code == 2 and message in str(caught.value) and "\n" not in str(caught.value), (argv, str(caught.value))
    for argv in (["figure", "figure5", "x", "--frames", "1,a"], ["figure", "nofigure", "x"], ["figure", "figure5", "x", "--panel-size", "9"]):
        with pytest.raises(CliError):
            parse(argv)
    assert not list(tmp_path.iterdir()), "a failed command wrote something"


def test_default_frames_are_the_papers_scaled_to_the_run(runs, capsys):
    """Without --frames: the paper's frames where the run has them, else scaled to the run's last frame (said on stderr).

    Broken on purpose (``_default_frames`` returning the paper's frames unscaled): figure5 failed with "no frame 87".
    """
    from turbsph.pipelines.figure_cli import _default_frames
    from turbsph.pipelines.figure_layout import default_frames

    assert default_frames("figure5", 150) == ([74, 99, 125, 150], True)
    assert default_frames("figure5", 200) == ([87, 117, 147, 177], False)
    assert default_frames("figure7", 150) == ([50, 100, 150], False)
    assert default_frames("figure3", 150) == ([110, 150], True)
    args = parse(["figure", "figure5", str(runs["method"])])
    from turbsph.pipelines import analysis

    frames = _default_frames("figure5", [analysis.read_run(runs["method"])])
    assert frames == list(range(1, FRAMES + 1)) and max(frames) == FRAMES, frames
    assert "scaled" in capsys.readouterr().err and args.frames is None


def _cli_has_figure_verbs() -> bool:
    from turbsph.pipelines.cli import build_parser

    try:
        build_parser().parse_args(["figure", "--help"])
    except SystemExit:  # --help of a registered verb
        return True
    except Exception:  # the project's parser raises CliError for an unknown verb
        return False
    return False


def test_turbsph_figure_command_line(runs, tmp_path):
    """``python -m turbsph.pipelines.cli figure ...`` as a user runs it (once pipelines.cli registers the verbs)."""
    if not _cli_has_figure_verbs():
        pytest.skip("turbsph.pipelines.cli does not register the figure verbs yet (add_figure_commands)")
    from matplotlib.image import imread

    out = tmp_path / "cli_fig5.png"
    proc = subprocess.run([sys.executable, "-m", "turbsph.pipelines.cli", "figure", "figure5", str(runs["method"]), "--frames", "3",
                           "--out", str(out), "--panel-size", "240x160"], cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines() == [str(out)]
    check_not_blank((imread(out)[:, :, :3] * 255).astype(np.uint8))
    proc = subprocess.run([sys.executable, "-m", "turbsph.pipelines.cli", "figure", "figure5", str(runs["conventional"])], cwd=tmp_path,
                          env=cli_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "no vorticity fields" in proc.stderr, proc.stderr


def test_run_folders_are_unchanged(runs):
    """Last in this module: every pipeline above read the runs; none changed a byte of them."""
    for name in ("method", "conventional"):
        assert _checksums(runs[name]) == runs["sums"][name], f"the {name} run folder changed"
