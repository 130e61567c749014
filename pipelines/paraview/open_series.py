"""Open a turbsph series in ParaView with the project's fields set up; save a screenshot and/or a state file.

    pvbatch open_series.py SERIES.pvd [--screenshot OUT.png] [--state OUT.pvsm]
            [--field auto|speed|vorticity_normal_magnitude|...] [--frame N] [--view auto|below|front|orbit]
            [--size 1200x800] [--obstacles show|hide|auto] [--walls show|hide]

SERIES may also be a run folder. Find this script with
``python -c "import turbsph.pipelines.paraview as p, os; print(os.path.dirname(p.__file__))"``.
It runs under ``pvbatch`` or ``pvpython`` (ParaView 5.10+; on a machine without a
display start ``Xvfb`` and set ``DISPLAY``, or use an EGL/OSMesa ParaView build).
Open the saved ``.pvsm`` in the ParaView GUI with File > Load State.

What is set up:

- the particle series as Point Gaussian spheres of the scene's spacing, coloured by ``--field``;
- one colour map per field, blue (low) to red (high) ("Jet", as the figures), its range fixed to 0 .. the 99.5th
  percentile of the field over all frames (as the turbsph figures), so frames compare; vorticity maps
  are titled per scale (omega_L etc.);
- the instant-kernel series ``<name>_kernels.pvd`` (hidden), the water surface ``<name>_surface.pvd``
  (``turbsph run --surface``; hidden unless ``--surface show``) and obstacle surfaces ``*.vtp`` beside it;
- the domain walls ``<name>_domain.vtp`` (written by ``turbsph run``) as the tank's outline (its edges, no diagonals)
  and the simulated time as an annotation (``t = 1.23 s``);
- a camera that suits the scene (``--view auto``, the default: from the front, the +z side, for a scene without
  emitters such as the dam break or a thin slab periodic in z; an orbit view for scenes with emitters such as the
  stream), the Figure-5 camera (``--view below``: under the floor looking up, +x to the right, obstacles hidden),
  a front view or an orbit view;
- progress on stdout while the frames are read (the colour ranges read every frame).

The state file's data paths are written relative to the state file's folder, so a run folder with its state
file inside can be moved or copied: open it with ``cd RUN_DIR && paraview --state=view.pvsm``, in pvpython with
``simple.LoadState(path, data_directory=RUN_DIR)``, or in the GUI with File > Load State and "Search files under
specified directory" (the state file's folder). ParaView 5.11 resolves a relative path against the current folder.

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
    parser.add_argument("--field", default="auto", help="point field to colour by (auto: vorticity_normal_magnitude where the run has it, else speed)")
    parser.add_argument("--frame", type=int, default=-1, help="frame position to show (negative: from the end; default the last)")
    parser.add_argument("--view", choices=("auto", "below", "front", "orbit"), default="auto",
                        help="camera (auto: one that suits the scene, see above; below: the paper's Figure 5)")
    parser.add_argument("--size", default="1200x800", help="screenshot size WIDTHxHEIGHT in pixels")
    parser.add_argument("--obstacles", choices=("show", "hide", "auto"), default="auto", help="obstacle surfaces (auto: hidden from below)")
    parser.add_argument("--walls", choices=("show", "hide"), default="show", help="the tank's outline (the domain walls)")
    parser.add_argument("--surface", choices=("show", "hide"), default="hide", help="the water surface series <name>_surface.pvd, where the run has one")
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
        candidates = sorted(f for f in os.listdir(path) if f.endswith(".pvd") and not f.endswith(("_kernels.pvd", "_surface.pvd")))
        if len(candidates) != 1:
            raise SystemExit("open_series.py: %s: expected one particle series (.pvd), found %d" % (path, len(candidates)))
        return os.path.abspath(os.path.join(path, candidates[0]))
    if not os.path.isfile(path):
        raise SystemExit("open_series.py: %s: no such file or folder" % path)
    return os.path.abspath(path)


def run_record(pvd):
    """The run.json beside a series ({} where there is none or it cannot be read)."""
    path = os.path.join(os.path.dirname(pvd), "run.json")
    try:
        with open(path) as handle:
            record = json.load(handle)
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def obstacle_files(pvd, record):
    """The obstacle surfaces beside the series (run.json's list; else every .vtp but the domain walls)."""
    folder = os.path.dirname(pvd)
    if "obstacle_files" in record:
        files = [os.path.join(folder, name) for name in record["obstacle_files"]]
    else:
        names = [o.get("name") for o in record.get("scene", {}).get("obstacles", []) if o.get("name")]
        files = [os.path.join(folder, "%s.vtp" % name) for name in names]
        if not names:
            files = [os.path.join(folder, f) for f in sorted(os.listdir(folder)) if f.endswith(".vtp") and not f.endswith("_domain.vtp")]
    return [f for f in files if os.path.isfile(f)]


def walls_file(pvd, record):
    """The domain walls ``<name>_domain.vtp`` beside the series, or None."""
    name = record.get("domain_walls") or "%s_domain.vtp" % os.path.splitext(os.path.basename(pvd))[0]
    path = os.path.join(os.path.dirname(pvd), name)
    return path if os.path.isfile(path) else None


def suited_view(record):
    """``--view auto``: the orbit view for a scene with emitters (the stream), else the front (the dam break, slabs)."""
    scene = record.get("scene", {})
    return "orbit" if scene.get("emitters") else "front"


def progress(message):
    print("open_series.py: %s" % message)
    sys.stdout.flush()


def relative_state_paths(state_path):
    """Rewrite the data file paths of a saved .pvsm relative to its folder (ParaView 5.11's SaveState writes them absolute).

    Returns the number of paths rewritten. The file is replaced atomically.
    """
    import xml.etree.ElementTree as ElementTree

    folder = os.path.dirname(os.path.abspath(state_path))
    tree = ElementTree.parse(state_path)
    changed = 0
    for prop in tree.getroot().iter("Property"):
        if prop.get("name") not in ("FileName", "FileNames", "FileNameInfo"):
            continue
        for element in prop.iter("Element"):
            value = element.get("value") or ""
            if os.path.isabs(value) and os.path.exists(value):
                element.set("value", os.path.relpath(value, folder))
                changed += 1
    tmp = state_path + ".tmp"
    tree.write(tmp, encoding="utf-8", xml_declaration=True)
    os.replace(tmp, state_path)
    return changed


def field_ranges_over_time(source, fields, percentile=99.5):
    """{field: (lo, hi)} over every time step, each frame read once: lo the minimum, hi the ``percentile`` of all values.

    The percentile (as the turbsph figures use) keeps one outlier from darkening every frame; without
    numpy in ParaView's Python it is the maximum. Prints progress every tenth of the frames.
    """
    from paraview import servermanager

    try:
        import numpy
        from vtkmodules.util.numpy_support import vtk_to_numpy
    except ImportError:
        numpy = None
    lo, hi, values = {}, {}, {field: [] for field in fields}
    times = list(source.TimestepValues or [0.0])
    every = max(1, len(times) // 10)
    for position, t in enumerate(times):
        if position % every == 0 or position == len(times) - 1:
            progress("colour ranges: frame %d/%d" % (position + 1, len(times)))
        source.UpdatePipeline(t)
        data = None
        if numpy is not None:
            data = servermanager.Fetch(source)
            if data.IsA("vtkMultiBlockDataSet"):
                data = data.GetBlock(0)
        for field in fields:
            array = source.PointData[field]
            if array is None:
                continue
            a, b = array.GetRange()
            lo[field] = min(lo.get(field, a), a)
            hi[field] = max(hi.get(field, b), b)
            if data is not None:
                values[field].append(vtk_to_numpy(data.GetPointData().GetArray(field)).reshape(-1))
    ranges = {}
    for field in fields:
        if field not in lo:
            ranges[field] = (0.0, 1.0)
            continue
        top = float(numpy.percentile(numpy.concatenate(values[field]), percentile)) if values[field] else hi[field]
        ranges[field] = (lo[field], top if top > lo[field] else lo[field] + 1.0)
    return ranges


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
    record = run_record(pvd)
    view_mode = suited_view(record) if args.view == "auto" else args.view

    reader = simple.PVDReader(registrationName=name, FileName=pvd)
    times = list(reader.TimestepValues or [0.0])
    progress("opened %s: %d frames, t = %g .. %g s; %s view" % (pvd, len(times), times[0], times[-1], view_mode))
    if args.field == "auto":
        args.field = "vorticity_normal_magnitude" if "vorticity_normal_magnitude" in reader.PointData.keys() else "speed"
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
    ranges = field_ranges_over_time(reader, fields)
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

    walls = walls_file(pvd, record)
    if walls:  # the tank: the edges of its wall faces (no triangle diagonals), grey
        wall_reader = simple.XMLPolyDataReader(registrationName=os.path.basename(walls), FileName=[walls])
        outline = simple.FeatureEdges(registrationName="tank outline", Input=wall_reader)
        outline.BoundaryEdges, outline.FeatureEdges, outline.NonManifoldEdges, outline.ManifoldEdges = 1, 1, 0, 0
        outline_display = simple.Show(outline, view)
        outline_display.ColorArrayName = ["POINTS", ""]  # a solid colour (the edges carry no field)
        outline_display.DiffuseColor = outline_display.AmbientColor = [0.35, 0.35, 0.35]
        outline_display.LineWidth = 2.0
        if args.walls == "hide":
            simple.Hide(outline, view)

    annotation = simple.AnnotateTimeFilter(registrationName="time", Input=reader)
    annotation.Format = "t = {time:.2f} s"
    annotation_display = simple.Show(annotation, view)
    annotation_display.WindowLocation = "Upper Left Corner"
    annotation_display.FontSize = 20
    annotation_display.Color = [0.1, 0.1, 0.1]

    surface = os.path.join(os.path.dirname(pvd), "%s_surface.pvd" % name)
    if os.path.isfile(surface):  # turbsph run --surface: the water surface per frame, light blue, half transparent
        surface_reader = simple.PVDReader(registrationName="%s_surface" % name, FileName=surface)
        surface_display = simple.Show(surface_reader, view)
        surface_display.ColorArrayName = ["POINTS", ""]
        surface_display.DiffuseColor = [0.55, 0.75, 0.95]
        surface_display.Opacity = 0.5
        if args.surface == "hide":
            simple.Hide(surface_reader, view)

    show_obstacles = args.obstacles == "show" or (args.obstacles == "auto" and view_mode != "below")
    for path in obstacle_files(pvd, record):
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
    if walls and view_mode != "below":  # frame the whole tank, not only the water
        bounds = wall_reader.GetDataInformation().GetBounds()
    place_camera(view, bounds, view_mode, width / float(height))
    simple.Render(view)

    if args.screenshot:
        simple.SaveScreenshot(args.screenshot, view, ImageResolution=[width, height], TransparentBackground=0)
        print("open_series.py: screenshot %s" % os.path.abspath(args.screenshot))
    if args.state:
        simple.SaveState(args.state)
        relative_state_paths(args.state)
        folder = os.path.dirname(os.path.abspath(args.state))
        print("open_series.py: state %s (data paths relative to its folder: cd %s && paraview --state=%s)"
              % (os.path.abspath(args.state), folder, os.path.basename(args.state)))
    if not args.screenshot and not args.state:
        print("open_series.py: opened %s (%d frames); nothing to save (pass --screenshot or --state)" % (pvd, len(times)))
    return 0


if __name__ == "__main__":
    # no sys.exit(0): under pvbatch it tears the render window down too early (GLXBadContext, exit 1)
    main(sys.argv[1:])
