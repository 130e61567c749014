"""Open a turbsph series in ParaView with the project's fields set up; save a screenshot and/or a state file.

    pvbatch open_series.py SERIES.pvd [--screenshot OUT.png] [--state OUT.pvsm]
            [--field vorticity_normal_magnitude] [--frame N] [--view below|front|orbit]
            [--size 1200x800] [--obstacles show|hide]

SERIES may also be a run folder. Find this script with
``python -c "import pipelines.paraview, os; print(os.path.dirname(pipelines.paraview.__file__))"``.
It runs under ``pvbatch`` or ``pvpython`` (ParaView 5.10+; on a machine without a
display start ``Xvfb`` and set ``DISPLAY``, or use an EGL/OSMesa ParaView build).
Open the saved ``.pvsm`` in the ParaView GUI with File > Load State.

What is set up:

- the particle series as Point Gaussian spheres of the scene's spacing, coloured by ``--field``;
- one colour map per field, blue (low) to red (high) ("Jet", as the figures), its range fixed to 0 .. the 99.5th
  percentile of the field over all frames (as the turbsph figures), so frames compare; vorticity maps
  are titled per scale (omega_L etc.);
- the instant-kernel series ``<name>_kernels.pvd`` (hidden) and obstacle surfaces ``*.vtp`` beside it;
- the Figure-5 camera (``--view below``: under the floor looking up, +x to the right, obstacles hidden),
  a front view or an orbit view.

This file is a ParaView script, not a module of turbsph: it imports only ParaView and the standard library.
"""

import argparse
import json
import os
import sys

PRESET = "Jet"
FALLBACK_PRESETS = ("Turbo", "Rainbow Uniform", "Cool to Warm")
TITLES = {
    "vorticity_large_magnitude": "omega_L magnitude (1/s)",
    "vorticity_normal_magnitude": "omega_N magnitude (1/s)",
    "vorticity_small_magnitude": "omega_S magnitude (m/s^3)",
    "speed": "speed (m/s)",
    "density": "density (kg/m^3)",
    "pressure": "pressure (Pa)",
}


def parse_arguments(argv):
    parser = argparse.ArgumentParser(prog="open_series.py", description="Open a turbsph series in ParaView.")
    parser.add_argument("series", help="a .pvd written by turbsph run, or its run folder")
    parser.add_argument("--screenshot", help="write a PNG of the view")
    parser.add_argument("--state", help="write a ParaView state file (.pvsm) to open in the GUI")
    parser.add_argument("--field", default="vorticity_normal_magnitude", help="point field to colour by (default vorticity_normal_magnitude)")
    parser.add_argument("--frame", type=int, default=-1, help="frame position to show (negative: from the end; default the last)")
    parser.add_argument("--view", choices=("below", "front", "orbit"), default="below", help="camera (below: the paper's Figure 5)")
    parser.add_argument("--size", default="1200x800", help="screenshot size WIDTHxHEIGHT in pixels")
    parser.add_argument("--obstacles", choices=("show", "hide", "auto"), default="auto", help="obstacle surfaces (auto: hidden from below)")
    return parser.parse_args(argv)


def series_file(path):
    """The particle .pvd of a run folder (the scene's name from run.json, else the one non-kernel .pvd)."""
    if os.path.isdir(path):
        record = os.path.join(path, "run.json")
        if os.path.isfile(record):
            with open(record) as handle:
                name = json.load(handle).get("scene", {}).get("name")
            candidate = os.path.join(path, "%s.pvd" % name)
            if name and os.path.isfile(candidate):
                return os.path.abspath(candidate)
        candidates = sorted(f for f in os.listdir(path) if f.endswith(".pvd") and not f.endswith("_kernels.pvd"))
        if len(candidates) != 1:
            raise SystemExit("open_series.py: %s: expected one particle series (.pvd), found %d" % (path, len(candidates)))
        return os.path.abspath(os.path.join(path, candidates[0]))
    if not os.path.isfile(path):
        raise SystemExit("open_series.py: %s: no such file or folder" % path)
    return os.path.abspath(path)


def obstacle_files(pvd):
    folder = os.path.dirname(pvd)
    record = os.path.join(folder, "run.json")
    names = []
    if os.path.isfile(record):
        with open(record) as handle:
            names = [o.get("name") for o in json.load(handle).get("scene", {}).get("obstacles", []) if o.get("name")]
    files = [os.path.join(folder, "%s.vtp" % name) for name in names]
    if not names:
        files = [os.path.join(folder, f) for f in sorted(os.listdir(folder)) if f.endswith(".vtp")]
    return [f for f in files if os.path.isfile(f)]


def field_range_over_time(simple, source, field, percentile=99.5):
    """(lo, hi) of a point field over every time step: lo the minimum, hi the ``percentile`` of all values.

    The percentile (as the turbsph figures use) keeps one outlier from darkening every frame; without
    numpy in ParaView's Python it is the maximum.
    """
    from paraview import servermanager

    try:
        import numpy
        from vtkmodules.util.numpy_support import vtk_to_numpy
    except ImportError:
        numpy = None
    lo, hi, values = None, None, []
    for t in source.TimestepValues or [0.0]:
        source.UpdatePipeline(t)
        array = source.PointData[field]
        if array is None:
            continue
        a, b = array.GetRange()
        lo = a if lo is None else min(lo, a)
        hi = b if hi is None else max(hi, b)
        if numpy is not None:
            data = servermanager.Fetch(source)
            if data.IsA("vtkMultiBlockDataSet"):
                data = data.GetBlock(0)
            values.append(vtk_to_numpy(data.GetPointData().GetArray(field)).reshape(-1))
    if lo is None:
        return 0.0, 1.0
    if values:
        hi = float(numpy.percentile(numpy.concatenate(values), percentile))
    return lo, hi if hi > lo else lo + 1.0


def colour_map(simple, field, value_range):
    """The field's lookup table: blue (low) to red (high) over value_range, locked, titled."""
    lut = simple.GetColorTransferFunction(field)
    names = simple.GetLookupTableNames() if hasattr(simple, "GetLookupTableNames") else []
    preset = next((p for p in (PRESET,) + FALLBACK_PRESETS if not names or p in names), PRESET)
    lut.ApplyPreset(preset, True)
    low = 0.0 if field.endswith("_magnitude") or field == "speed" else value_range[0]
    lut.RescaleTransferFunction(low, value_range[1])
    lut.AutomaticRescaleRangeMode = "Never"
    simple.GetOpacityTransferFunction(field).RescaleTransferFunction(low, value_range[1])
    return lut


def field_value(source, name, default):
    array = source.FieldData[name]
    return array.GetRange()[0] if array is not None else default


def place_camera(view, bounds, mode, aspect):
    """Frame the data bounds (room for the colour bar) from below (Figure 5), the front (+z side) or an orbit view."""
    import math

    lo, hi = bounds[0::2], bounds[1::2]
    center = [(a + b) / 2.0 for a, b in zip(lo, hi)]
    half = [(b - a) / 2.0 for a, b in zip(lo, hi)]
    if mode == "below":
        eye, up = (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)
        across, vertical, depth = half[0], half[2], half[1]
    elif mode == "front":
        eye, up = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
        across, vertical, depth = half[0], half[1], half[2]
    else:
        eye, up = (-0.5, 0.45, 0.74), (0.0, 1.0, 0.0)
        radius = math.sqrt(sum(h * h for h in half))
        across, vertical, depth = radius, radius, radius
    tan_half = math.tan(math.radians(15.0))
    distance = 1.3 * max(across / (tan_half * aspect), vertical / tan_half) + depth
    view.CameraFocalPoint = center
    view.CameraPosition = [c + distance * e for c, e in zip(center, eye)]
    view.CameraViewUp = list(up)
    view.CameraViewAngle = 30.0


def main(argv):
    args = parse_arguments(argv)
    from paraview import simple

    pvd = series_file(args.series)
    name = os.path.splitext(os.path.basename(pvd))[0]
    width, height = (int(v) for v in args.size.lower().split("x"))

    reader = simple.PVDReader(registrationName=name, FileName=pvd)
    times = list(reader.TimestepValues or [0.0])
    if args.field not in reader.PointData.keys():
        raise SystemExit("open_series.py: %s has no point field %r (it has %s)" % (pvd, args.field, ", ".join(sorted(reader.PointData.keys()))))
    time = times[args.frame]
    scene = simple.GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    scene.AnimationTime = time

    view = simple.GetActiveViewOrCreate("RenderView")
    view.ViewSize = [width, height]
    view.ViewTime = time
    view.OrientationAxesVisibility = 1
    if hasattr(view, "UseColorPaletteForBackground"):
        view.UseColorPaletteForBackground = 0
    view.Background = [1.0, 1.0, 1.0]

    # one colour map per field (vorticity scales, speed), range over all frames
    fields = [f for f in TITLES if f in reader.PointData.keys()]
    ranges = {field: field_range_over_time(simple, reader, field) for field in fields}
    for field in fields:
        colour_map(simple, field, ranges[field])
    reader.UpdatePipeline(time)
    spacing = field_value(reader, "spacing", 0.02)

    display = simple.Show(reader, view)
    display.SetRepresentationType("Point Gaussian")
    display.ShaderPreset = "Sphere"
    display.GaussianRadius = 0.5 * spacing
    simple.ColorBy(display, ("POINTS", args.field))
    if args.field in ranges:  # ColorBy may rescale to the current frame: put the all-frames range back
        display.LookupTable = colour_map(simple, args.field, ranges[args.field])
    display.SetScalarBarVisibility(view, True)
    bar = simple.GetScalarBar(display.LookupTable, view)
    bar.Title = TITLES.get(args.field, args.field)
    bar.ComponentTitle = ""
    bar.TitleColor = bar.LabelColor = [0.1, 0.1, 0.1]
    bar.ScalarBarLength = 0.6
    bar.RangeLabelFormat = "%-#6.3g"

    kernels = os.path.join(os.path.dirname(pvd), "%s_kernels.pvd" % name)
    if os.path.isfile(kernels):
        kernel_reader = simple.PVDReader(registrationName="%s_kernels" % name, FileName=kernels)
        kernel_display = simple.Show(kernel_reader, view)
        kernel_display.SetRepresentationType("Point Gaussian")
        kernel_display.ShaderPreset = "Sphere"
        kernel_display.GaussianRadius = 0.5 * field_value(kernel_reader, "kernel_min_distance", 3.0 * spacing)
        simple.Hide(kernel_reader, view)

    show_obstacles = args.obstacles == "show" or (args.obstacles == "auto" and args.view != "below")
    for path in obstacle_files(pvd):
        obstacle = simple.XMLPolyDataReader(registrationName=os.path.basename(path), FileName=[path])
        obstacle_display = simple.Show(obstacle, view)
        obstacle_display.DiffuseColor = obstacle_display.AmbientColor = [0.9, 0.9, 0.9]
        simple.ColorBy(obstacle_display, None)
        if not show_obstacles:
            simple.Hide(obstacle, view)

    simple.SetActiveSource(reader)
    info = reader.GetDataInformation()
    bounds = info.GetBounds() if info.GetNumberOfPoints() else (0, 1, 0, 1, 0, 1)
    simple.Render(view)  # the first Render of a view resets its camera: let it, then place ours
    place_camera(view, bounds, args.view, width / float(height))
    simple.Render(view)

    if args.screenshot:
        simple.SaveScreenshot(args.screenshot, view, ImageResolution=[width, height], TransparentBackground=0)
        print("open_series.py: screenshot %s" % os.path.abspath(args.screenshot))
    if args.state:
        simple.SaveState(args.state)
        print("open_series.py: state %s" % os.path.abspath(args.state))
    if not args.screenshot and not args.state:
        print("open_series.py: opened %s (%d frames); nothing to save (pass --screenshot or --state)" % (pvd, len(times)))
    return 0


if __name__ == "__main__":
    # no sys.exit(0): under pvbatch it tears the render window down too early (GLXBadContext, exit 1)
    main(sys.argv[1:])
