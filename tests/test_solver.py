"""Solver behaviour: PCISPH convergence, conservation, determinism of the set-up, scene validation."""

import numpy as np
import pytest

from turbsph.solver.scene import SceneError, load_scene
from turbsph.solver.simulation import Simulation
from paths import SCENES


@pytest.mark.parametrize("target", [0.01, 0.003])
def test_pcisph_holds_density_error_target(target):
    scene = load_scene(SCENES / "quick.toml", [f"solver.pcisph.max_density_error={target}", "solver.pcisph.max_iterations=100"])
    sim = Simulation(scene, device="cpu")
    worst, iterations, steps = 0.0, 0, 0
    for _ in range(8):
        sim.advance_frame()
        st = sim.reset_stats()
        worst = max(worst, st.max_density_error)
        iterations += st.pressure_iterations
        steps += st.steps
    print(target, worst, iterations / steps)
    assert worst < target  # mean compression after every solve
    assert iterations / steps >= scene.solver.pcisph.min_iterations


def test_pcisph_stricter_target_costs_more_iterations():
    def mean_iterations(target):
        sim = Simulation(load_scene(SCENES / "quick.toml", [f"solver.pcisph.max_density_error={target}", "solver.pcisph.max_iterations=100"]), device="cpu")
        for _ in range(6):
            sim.advance_frame()
        return sim.stats.pressure_iterations / sim.stats.steps

    assert mean_iterations(0.001) > mean_iterations(0.02)


def test_mass_and_ids_conserved_in_a_dam_break():
    scene = load_scene(SCENES / "quick.toml", ["solver.method=wcsph"])
    sim = Simulation(scene, device="cpu")
    f0 = sim.frame()
    for _ in range(5):
        sim.advance_frame()
    f = sim.frame()
    assert f.particle_count == f0.particle_count
    assert np.array_equal(np.sort(f.point_data["id"]), np.sort(f0.point_data["id"]))
    # the wall particles sit half a spacing outside the domain faces: nothing may pass them
    half = 0.5 * scene.particles.spacing
    lo, hi = np.array(scene.domain.lo) - half, np.array(scene.domain.hi) + half
    assert ((f.positions > lo) & (f.positions < hi)).all()
    assert np.isfinite(f.point_data["velocity"]).all()
    assert f.time == pytest.approx(5 / scene.output.frame_rate, abs=1e-12)


def test_initial_density_is_rest_density_in_the_bulk_and_at_walls():
    sim = Simulation(load_scene(SCENES / "hydrostatic.toml"), device="cpu")
    f = sim.frame()
    y = f.positions[:, 1]
    rho = f.point_data["density"]
    below_surface = y < 0.4 - 2 * 0.02
    assert np.abs(rho[below_surface] / 1000.0 - 1.0).max() < 0.02  # walls calibrated (Model.wall_psi_scale)


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


BASE = (SCENES / "quick.toml").read_text()


@pytest.mark.parametrize(
    "edit, key, words",
    [
        (lambda s: s.replace("[solver]", "[solver]\nmetod = 1"), "solver.metod", "unknown key"),
        (lambda s: s.replace("spacing = 0.02", 'spacing = "small"'), "particles.spacing", "expected a number"),
        (lambda s: s.replace("spacing = 0.02", "spacing = -0.02"), "particles.spacing", "positive"),
        (lambda s: s.replace('method = "pcisph"', 'method = "sph"'), "solver.method", "one of"),
        (lambda s: s.replace("hi = [0.28, 0.4, 0.24]", "hi = [0.28, 0.9, 0.24]"), "fluid_blocks.0", "outside the domain"),
        (lambda s: s + '\n[[obstacles]]\nshape = "mesh"\nfile = "nope.obj"\n', "obstacles.0.file", "not found"),
        (lambda s: s + '\n[[obstacles]]\nshape = "sphere"\ncenter = [0.5, 0.1, 0.1]\n', "obstacles.0.radius", "needs"),
        (lambda s: s.replace("frames = 20", "frames = -3"), "output.frames", ">= 0"),
        (lambda s: s.replace("[solver]", "[solver]\nparticle_shifting = 0.05"), "solver.particle_shifting", "28.0 % of the domain"),
    ],
)
def test_bad_scenes_name_the_key(tmp_path, edit, key, words):
    with pytest.raises(SceneError) as err:
        load_scene(_write(tmp_path, edit(BASE)))
    msg = str(err.value)
    assert key in msg and words in msg and "\n" not in msg


def test_particle_shifting_is_refused_at_a_free_surface_and_kept_where_the_fluid_fills_the_domain():
    """The fluid's share of the domain is the exact volume of the blocks' union (overlaps counted once).

    Broken on purpose: the blocks' volumes summed instead of their union (the same block twice, 75 % of the tank, read
    150 % and was let through), and the check removed (every refusal below passed)."""
    from turbsph.solver.scene import _union_volume

    assert _union_volume([((0, 0, 0), (1, 1, 1)), ((0.5, 0, 0), (1, 1, 1))]) == pytest.approx(1.0, abs=1e-12)
    assert _union_volume([((0, 0, 0), (1, 2, 1)), ((2, 0, 0), (3, 1, 1))]) == pytest.approx(3.0, abs=1e-12)
    shift = "solver.particle_shifting=0.05"
    with pytest.raises(SceneError, match="fills 66.7 % of the domain"):  # the still tank: water 0.4 m deep in a 0.6 m box
        load_scene(SCENES / "hydrostatic.toml", [shift])
    twice = "fluid_blocks=[{lo=[0,0,0],hi=[0.3,0.6,0.12]},{lo=[0,0,0],hi=[0.3,0.6,0.12]}]"
    with pytest.raises(SceneError, match="fills 75.0 % of the domain"):
        load_scene(SCENES / "hydrostatic.toml", [twice, shift])
    with pytest.raises(SceneError, match="has emitters"):
        load_scene(SCENES / "stream.toml", [shift])
    full = "fluid_blocks=[{lo=[0,0,0],hi=[0.4,0.6,0.12]},{lo=[0.1,0,0],hi=[0.4,0.6,0.12]}]"  # overlapping, filling the box
    assert load_scene(SCENES / "hydrostatic.toml", [full, shift]).solver.particle_shifting == 0.05
    assert load_scene(SCENES / "taylor_green_2d.toml").solver.particle_shifting > 0  # fully periodic, filled


def test_overrides(tmp_path):
    s = load_scene(SCENES / "quick.toml", ["particles.spacing=0.05", "solver.method=wcsph", "fluid_blocks.0.velocity=[1, 0, 0]"])
    assert s.particles.spacing == 0.05 and s.solver.method == "wcsph" and s.fluid_blocks[0].velocity == (1.0, 0.0, 0.0)
    with pytest.raises(SceneError, match="fluid_blocks.3"):
        load_scene(SCENES / "quick.toml", ["fluid_blocks.3.lo=[0,0,0]"])
    with pytest.raises(SceneError, match="solver.cfl"):
        load_scene(SCENES / "quick.toml", ["solver.cfl=2.0"])


@pytest.mark.parametrize("name", ["quick", "dam_break", "hydrostatic", "taylor_green_2d", "dam_break_2d_ko"])
def test_sample_scenes_load(name):
    assert load_scene(SCENES / f"{name}.toml").name == name


def test_scene_format_doc_is_current():
    from turbsph.pipelines.scene_docs import render

    doc = (SCENES.parent / "docs" / "scene_format.md").read_text()
    assert doc == render(), "regenerate: python -m turbsph.pipelines.scene_docs > docs/scene_format.md"


def test_obstacles_of_every_shape_hold_the_fluid_out(tmp_path):
    import meshio

    from turbsph.solver import geometry

    # a closed cube mesh (12 triangles) as an OBJ file beside the scene
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    faces = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]]
    meshio.write(tmp_path / "cube.obj", meshio.Mesh(v, [("triangle", np.array(faces))]))
    text = BASE.replace("frames = 20", "frames = 6") + """
[[obstacles]]
shape = "sphere"
center = [0.45, 0.08, 0.12]
radius = 0.07

[[obstacles]]
shape = "cylinder"
base = [0.62, 0.0, 0.06]
axis = "y"
radius = 0.03
height = 0.3

[[obstacles]]
shape = "mesh"
file = "cube.obj"
scale = 0.08
translate = [0.62, 0.0, 0.14]

[[obstacles]]
shape = "box"
lo = [0.70, 0.0, 0.0]
hi = [0.78, 0.08, 0.24]
"""
    scene = load_scene(_write(tmp_path, text))
    sim = Simulation(scene, device="cpu")
    shapes = sim.boundary.shapes
    assert isinstance(shapes[2], geometry.TriangleMesh)
    meshes = sim.obstacle_meshes()
    assert len(meshes) == 4 and all(len(t) > 0 for _, _, t in meshes)
    for _ in range(scene.output.frames):
        sim.advance_frame()
    f = sim.frame()
    d = scene.particles.spacing
    inside = [int(shape.contains(f.positions.astype(np.float64)).sum()) for shape in shapes]
    print("fluid particles inside sphere, pole, mesh cube, box:", inside, "of", f.particle_count)
    # analytic solids get two boundary layers: nothing gets in; a mesh has one layer: a few may
    assert inside[0] == inside[1] == inside[3] == 0
    assert inside[2] <= 0.002 * f.particle_count
    sphere = shapes[0]
    r = np.linalg.norm(f.positions - np.array(sphere.center), axis=1)
    assert r.min() > sphere.radius - 0.5 * d
    assert np.isfinite(f.point_data["velocity"]).all()


def test_fluid_squeezed_against_an_obstacle_is_reported():
    """A fluid block flush against a box obstacle starts over-dense at the contact: one clear warning, with where."""
    import warnings as _w

    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation
    from paths import SCENES

    flush = ['obstacles=[{shape="box", lo=[0.28, 0.0, 0.0], hi=[0.4, 0.2, 0.24]}]']
    with _w.catch_warnings(record=True) as caught:
        _w.simplefilter("always")
        sim = Simulation(load_scene(SCENES / "quick.toml", flush), device="cpu")
    messages = [str(c.message) for c in caught if issubclass(c.category, RuntimeWarning)]
    assert sim.initial_compression > 0.02
    assert any("start compressed" in m and "obstacle" in m for m in messages), messages
    with _w.catch_warnings(record=True) as caught:
        _w.simplefilter("always")
        sim = Simulation(load_scene(SCENES / "quick.toml"), device="cpu")
    assert sim.initial_compression < 0.001
    assert not [c for c in caught if "start compressed" in str(c.message)]


@pytest.mark.parametrize("scene_file, open_x_minus", [("quick.toml", False), ("stream.toml", True)])
def test_the_wall_net_stops_a_particle_at_a_closed_walls_first_layer(scene_file, open_x_minus):
    """The drift's wall net on particles fired into the walls (dt = 1 ms): one that would land 1.9 spacings below the
    floor keeps its height, loses its downward velocity and keeps its tangential motion; the same at a closed -x face,
    while past an open one (the stream's outflow) it goes on, and so does one past the open face that falls below the
    floor's plane; one carried only a quarter spacing past the floor face (where a healthy run's fluid reaches), one
    already beyond the first layer moving back in, and one in the middle move by dt u exactly. Each netted
    particle-step is counted. Broken on purpose: the net removed from the drift (the first particle ended 1.9 spacings
    below the floor, the count stayed 0); the open-face exemption removed (the stream's falling outflow particle was
    netted); the net on inward motion too (the particle beyond the layer stayed there)."""
    import warp as wp

    from turbsph.solver.advection import FLAG_COUNT, FLAG_NETTED, FLAG_NETTED_PARTICLE, drift

    sim = Simulation(load_scene(SCENES / scene_file), device="cpu")
    d = np.float32(sim.model.spacing)
    lo = np.array(sim.scene.domain.lo, dtype=np.float32)
    mid = 0.5 * (lo + np.array(sim.scene.domain.hi, dtype=np.float32))
    dt = np.float32(1.0e-3)
    x = np.array([[mid[0], lo[1] + 0.1 * d, mid[2]], [lo[0] + 0.1 * d, mid[1], mid[2]], mid,
                  [mid[0], lo[1] + 0.1 * d, mid[2] + 2 * d], [mid[0] + 2 * d, lo[1] - 0.6 * d, mid[2]],
                  [lo[0] - 3 * d, lo[1] + 0.1 * d, mid[2]]], dtype=np.float32)
    v = np.array([[0.5, -2.0 * d / dt, 0.25], [-2.0 * d / dt, 0.3, 0.0], [1.0, -2.0, 0.5], [0.0, -0.35 * d / dt, 0.0],
                  [0.0, 0.05 * d / dt, 0.0], [0.0, -2.0 * d / dt, 0.0]], dtype=np.float32)
    if not open_x_minus:
        x, v = x[:5], v[:5]
    arr = lambda a: wp.array(a, dtype=wp.vec3, device="cpu")  # noqa: E731
    xs, vs, acc, acc_prev = arr(x), arr(v), arr(np.zeros_like(x)), arr(np.zeros_like(x))
    flags = wp.zeros(FLAG_COUNT, dtype=wp.int32, device="cpu")
    wp.launch(drift, len(x), inputs=[xs, vs, acc, acc_prev, wp.array([dt], dtype=float, device="cpu"), sim.params, flags,
                                     wp.zeros(1, dtype=wp.float64, device="cpu"), wp.zeros(1, dtype=wp.int64, device="cpu"),
                                     wp.ones(1, dtype=wp.float64, device="cpu"), wp.zeros(1, dtype=wp.int32, device="cpu")], device="cpu")
    xn, vn, f = xs.numpy(), vs.numpy(), flags.numpy()
    moved = lambda k: np.array_equal(xn[k], x[k] + dt * v[k]) and np.array_equal(vn[k], v[k])  # noqa: E731
    assert xn[0, 1] == x[0, 1] and vn[0, 1] == 0.0, (xn[0], vn[0])
    assert np.array_equal(xn[0, [0, 2]], x[0, [0, 2]] + dt * v[0, [0, 2]]) and np.array_equal(vn[0, [0, 2]], v[0, [0, 2]])
    assert moved(2) and moved(3) and moved(4)
    if open_x_minus:
        assert moved(1) and moved(5)
        assert f[FLAG_NETTED] == 1 and f[FLAG_NETTED_PARTICLE] == 0, f
    else:
        assert xn[1, 0] == x[1, 0] and vn[1, 0] == 0.0 and vn[1, 1] == v[1, 1]
        assert f[FLAG_NETTED] == 2 and f[FLAG_NETTED_PARTICLE] == 1, f
    assert not f[:FLAG_NETTED].any(), f


def test_a_particle_driven_into_the_floor_is_netted_counted_and_reported():
    """The quick dam break with one particle of its bottom layer fired at the floor at 20 m/s in a step its CFL did not
    choose (the speed set after the start's was measured; where the step resolves the impact, even at 200 m/s, the
    wall's pressure stops the particle above its first layer): the run goes on, no particle gets past the floor's
    first wall layer, the frame's field data ``wall_net`` and the run's count say how many particle-steps the net
    stopped, and one warning says where. Broken on purpose: the net removed from the drift (the particle went through
    the floor: the detector stopped the run at step 64, 0.53 m below it)."""
    import warnings

    sim = Simulation(load_scene(SCENES / "quick.toml"), device="cpu")
    n = sim.state.count
    x = sim.state.x.numpy()[:n]
    k = int(np.argmin(x[:, 1] + 1e-3 * np.abs(x[:, 0] - x[:, 0].mean())))
    v = sim.state.v_half.numpy()
    v[k] = (0.0, -20.0, 0.0)  # after the start's speed was measured: the first step (2 ms) would carry it 2 spacings deep
    sim.state.v_half.assign(v)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim.advance_frame()
        frame = sim.frame()
        sim.advance_frame()
    netted = [str(c.message) for c in caught if "wall net" in str(c.message)]
    assert len(netted) == 1 and "particle" in netted[0] and " m at the frame's end)" in netted[0], netted
    assert 1 <= frame.field_data["wall_net"] <= 20, frame.field_data["wall_net"]
    assert sim.health.wall_net_total >= frame.field_data["wall_net"]
    floor_layer = sim.scene.domain.lo[1] - 0.5 * sim.model.spacing
    assert sim.state.x.numpy()[:n, 1].min() >= floor_layer


def test_steps_taken_after_a_frame_run_on_past_its_end():
    """``Simulation.step()`` called on after :meth:`advance_frame`, past the end time of the frame being stepped towards,
    takes free steps of the CFL size: the time advances and the fluid stays finite.

    Broken on purpose: the old clamp to the frame end (dt = remaining, which is <= 0 there): dt was 0 from the first
    step past the end (failed on dt > 0; in the 24k dam break PCISPH's positions went non-finite 10 steps on)."""
    sim = Simulation(load_scene(SCENES / "quick.toml"), device="cpu")
    sim.advance_frame()
    frame_end = (sim.frame_index + 1) * sim.scene.output.frame_dt
    for _ in range(2000):
        if sim.time >= frame_end:
            break
        sim.step()
    assert sim.time == pytest.approx(frame_end, rel=1e-6)
    for _ in range(12):
        sim.step()
        assert float(sim.state.dt.numpy()[0]) >= sim.scene.solver.min_dt
    assert sim.time > frame_end + 12 * sim.scene.solver.min_dt
    assert np.isfinite(sim.state.x.numpy()[: sim.state.count]).all()
