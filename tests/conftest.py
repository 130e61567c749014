import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

# One CPU thread per launch in each test process: xdist already runs one worker per core, and
# range launches on top would oversubscribe them (solver/passes.py). tests/test_cpu_threads.py sets
# its own thread counts; TURBSPH_CPU_THREADS=2 pytest ... runs the whole suite threaded.
os.environ.setdefault("TURBSPH_CPU_THREADS", "1")


# ------------------------------------------------------------------------------------ scheduling
#
# The suite runs on 2 xdist workers (pyproject: -n auto --dist loadgroup --no-loadscope-reorder). Two things
# decide its wall time besides the tests themselves:
#
# * A module-scoped fixture (a simulation run the module's tests all read) is set up once per worker that
#   runs one of its tests. Every test of a module that uses a module-scoped fixture of that module is put in
#   one xdist group, so one worker runs them all, one after another, and sets the fixture up once.
# * A long test that starts last runs alone on one core while the other core idles. The known-slow tests
#   (and groups) below start first, the longest first; everything else keeps its collection order after them.
#
# Seconds: `pytest --durations` of the whole suite on the 2-core VM (2 workers, on a busy machine, halved),
# rounded; only the order matters, so they need updating only when a test becomes much faster or slower.
# A nodeid matches every key it starts with; tests not listed count 0 s.
SLOW_SECONDS = {
    "tests/test_fresh_clone.py::test_a_fresh_clone_installs_and_runs_from_anywhere": 100,
    "tests/test_validation.py::test_hydrostatic_pressure[wcsph": 85,
    "tests/test_validation.py::test_hydrostatic_pressure[dfsph": 50,
    "tests/test_scenes.py::test_scene_runs_to_its_last_figure_frame_at_reduced_resolution[dam_break-": 55,
    "tests/test_scenes.py::test_scene_runs_to_its_last_figure_frame_at_reduced_resolution[stream-": 50,
    "tests/test_scenes.py::test_scene_runs_to_its_last_figure_frame_at_reduced_resolution[dam_break_sphere-": 35,
    "tests/test_turbulence.py::test_each_term_runs_stably_and_writes_its_field[overrides3-fields3]": 34,
    "tests/test_figures.py::test_figure5_rows_share_a_range_and_red_is_the_largest_vorticity": 29,  # + the module's runs
    "tests/test_figures.py::test_figure3_speed_side_by_side": 5,
    "tests/test_figures.py::test_analyze_writes_energy_enstrophy_histograms": 5,
    "tests/test_figures.py::test_turbsph_figure_command_line": 6,
    "tests/test_paraview_script.py::test_a_moved_run_folder_still_opens_its_state": 25,
    "tests/test_paraview_script.py::test_the_state_file_opens_in_paraview": 15,
    "tests/test_paraview_script.py::test_pvbatch_screenshot_and_state": 12,  # + the module's run
    "tests/test_paraview_script.py::test_a_missing_field_is_a_one_line_error": 5,
    "tests/test_checkpoint.py::test_kill_left_a_checkpoint_before_the_kill": 17,  # the module's kill and resume
    "tests/test_checkpoint.py::test_round_trip_with_dfsph_keeps_its_warm_start": 22,
    "tests/test_reorder_snapshot.py::test_sorting_changes_the_order_not_the_flow": 22,
    "tests/test_spheric.py::test_bench_case_smoke": 21,
    "tests/test_graph.py::test_a_graph_that_cannot_be_instantiated_falls_back_one_level": 19,
    "tests/test_graph.py::test_step_level_graphs_equal_host_loop_frames": 19,
    "tests/test_graph.py::test_graph_frames_equal_host_loop_frames[wcsph]": 18,
    "tests/test_graph.py::test_graph_frames_equal_host_loop_frames[pcisph+method]": 11,
    "tests/test_graph.py::test_slot_major_lists_give_the_particle_major_frames": 9,
    "tests/test_validation.py::test_taylor_green_decay": 18,
    "tests/test_validation.py::test_dam_break_surge_front": 17,
    "tests/test_validation.py::test_hydrostatic_pressure[pcisph": 13,
    "tests/test_solver.py::test_pcisph_stricter_target_costs_more_iterations": 18,
    "tests/test_solver.py::test_mass_and_ids_conserved_in_a_dam_break": 18,
    "tests/test_solver.py::test_pcisph_holds_density_error_target[0.003]": 14,
    "tests/test_solver.py::test_obstacles_of_every_shape_hold_the_fluid_out": 10,
    "tests/test_solver.py::test_pcisph_holds_density_error_target[0.01]": 8,
    "tests/test_scenes.py::test_stream_emits_removes_and_keeps_the_count_bounded[method]": 18,
    "tests/test_scenes.py::test_stream_emits_removes_and_keeps_the_count_bounded[conventional]": 12,
    "tests/test_cpu_threads.py::test_threaded_frames_are_bitwise_the_serial_frames[wcsph]": 16,
    "tests/test_cpu_threads.py::test_threaded_frames_are_bitwise_the_serial_frames[pcisph+method]": 12,
    "tests/test_cpu_threads.py::test_threaded_graph_frames_equal_threaded_host_loop_frames": 9,
    "tests/test_cli_runs.py::test_resume_frames_extends_a_finished_run_bitwise": 15,
    "tests/test_cli_runs.py::test_a_run_of_another_scene_in_the_folder_is_refused": 7,
    "tests/test_cli_runs.py::test_extending_an_emitter_run_grows_its_capacity": 7,
    "tests/test_cli_runs.py::test_a_signal_stops_the_run_after_its_frame_and_says_how_to_resume": 6,
    "tests/test_dfsph.py::test_graph_frames_equal_host_loop_frames[dfsph+method]": 14,
    "tests/test_dfsph.py::test_constant_density_solve_holds_its_tolerance[0.0003]": 8,
    "tests/test_bench_accuracy.py::test_quick_run_writes_json_table_and_plots": 12,  # + the module's bench run
    "tests/test_bench_accuracy.py::test_poiseuille_start_up_matches_the_series_solution": 12,
    "tests/test_bench_accuracy.py::test_poiseuille_with_the_full_method_stays_within_two_points_of_conventional": 30,
    "tests/test_cuda_build.py::test_module_compiles_for_sm90[turbsph.solver.turbulence.instant_kernels]": 12,
    "tests/test_cuda_build.py::test_module_compiles_for_sm90[turbsph.solver.pressure.dfsph]": 10,
    "tests/test_cli.py::test_existing_series_needs_overwrite": 10,
    "tests/test_cli.py::test_interrupt_exits_130_and_keeps_the_frames": 7,
    "tests/test_turbulence.py::test_cli_writes_vorticity_fields_and_the_kernel_series": 10,
    "tests/test_turbulence.py::test_each_term_runs_stably_and_writes_its_field[overrides2-fields2]": 8,
    "tests/test_cli_output_readers.py::test_pvbatch_screenshot_under_xvfb": 8,
    "tests/test_surface.py::test_run_with_surface_writes_a_surface_series": 8,
}


def _seconds(nodeid: str) -> float:
    return sum(s for key, s in SLOW_SECONDS.items() if nodeid.startswith(key))


def _module_fixture_group(item) -> str | None:
    """The module's nodeid where ``item`` uses a module-scoped fixture defined in its own module, else None."""
    module = item.getparent(pytest.Module)
    info = getattr(item, "_fixtureinfo", None)
    if module is None or info is None:
        return None
    for name in item.fixturenames:
        defs = info.name2fixturedefs.get(name)
        if defs and defs[-1].scope == "module" and defs[-1].baseid == module.nodeid:
            return module.nodeid
    return None


def pytest_collection_modifyitems(config, items):
    units: dict[str, list[int]] = {}
    for i, item in enumerate(items):
        group = _module_fixture_group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
        units.setdefault(group or item.nodeid, []).append(i)
    unit_of = {i: unit for unit, members in units.items() for i in members}
    cost = {unit: sum(_seconds(items[i].nodeid) for i in members) for unit, members in units.items()}
    first = {unit: members[0] for unit, members in units.items()}
    order = sorted(range(len(items)), key=lambda i: (-cost[unit_of[i]], first[unit_of[i]], i))
    items[:] = [items[i] for i in order]
