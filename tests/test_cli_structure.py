"""The CLI's module structure: one error class in ``turbsph.pipelines.errors``, no import circle, one command table."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_figure_verbs_do_not_import_the_cli():
    """``turbsph.pipelines.figure_cli`` takes CliError from ``turbsph.pipelines.errors``, not from ``turbsph.pipelines.cli`` (no circle).

    Broken on purpose (``import pipelines.cli`` added to figure_cli): fails.
    """
    code = "import sys, pipelines.figure_cli; sys.exit(1 if 'turbsph.pipelines.cli' in sys.modules else 0)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, "turbsph.pipelines.figure_cli imports pipelines.cli" + proc.stderr


def test_one_error_class_and_the_exit_codes():
    """Both modules raise the one ``turbsph.pipelines.errors.CliError``; the exit codes are the README's.

    Broken on purpose (a second ``class CliError`` in figure_cli): fails.
    """
    from turbsph.pipelines import cli, errors, figure_cli

    assert cli.CliError is errors.CliError is figure_cli.CliError
    assert (errors.EXIT_OK, errors.EXIT_INTERNAL, errors.EXIT_BAD_INPUT, errors.EXIT_UNSTABLE, errors.EXIT_OUTPUT,
            errors.EXIT_INTERRUPTED, errors.EXIT_TERMINATED) == (0, 1, 2, 3, 4, 130, 143)
    assert not hasattr(figure_cli, "_exit_output")


def test_every_subcommand_comes_from_the_command_table():
    """The parser's verbs are exactly ``cli.COMMANDS``; each dispatches through its entry.

    Broken on purpose (``figure`` registered outside the table): fails.
    """
    from turbsph.pipelines import cli, errors

    parser = cli.build_parser()
    verbs = next(a for a in parser._actions if a.dest == "command").choices
    assert list(verbs) == list(cli.COMMANDS) == ["run", "bench", "figure", "analyze", "surface"]
    with pytest.raises(cli.CliError) as caught:
        cli.COMMANDS["figure"][1](parser.parse_args(["figure", "figure5", str(REPO / "no_such_run")]))
    assert caught.value.code == errors.EXIT_BAD_INPUT and "no such run folder" in str(caught.value)


def test_figure_error_under_python_m_is_one_line():
    """``python -m turbsph.pipelines.cli figure ...`` (cli is ``__main__``) still catches the verb's CliError: exit 2, one line."""
    proc = subprocess.run([sys.executable, "-m", "turbsph.pipelines.cli", "figure", "figure5", "no_such_run"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == "turbsph: error: no_such_run: no such run folder\n"


CLI_PARTS = ["run_command", "run_arguments", "run_console", "run_folder", "run_resume", "run_signals", "surface_command",
             "warp_setup", "cli_common", "figure_cli", "figures", "surface_figures", "rendering", "figure_layout"]


@pytest.mark.parametrize("module", CLI_PARTS)
def test_the_cli_parts_do_not_import_the_cli(module):
    """Every module the CLI is made of imports without ``turbsph.pipelines.cli`` (the table imports them, never back).

    Broken on purpose (``from turbsph.pipelines.cli import _Parser`` added to run_command): fails for run_command.
    """
    code = f"import sys, turbsph.pipelines.{module}; sys.exit(1 if 'turbsph.pipelines.cli' in sys.modules else 0)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f"turbsph.pipelines.{module} imports turbsph.pipelines.cli" + proc.stderr


def test_no_cli_or_output_module_is_over_600_lines():
    """``pipelines/*.py`` and ``vtk_io/*.py`` stay at most 600 lines (one responsibility a module).

    Broken on purpose (the old 989-line cli.py restored): fails.
    """
    long = {str(p.relative_to(REPO)): n for p in [*REPO.glob("pipelines/*.py"), *REPO.glob("vtk_io/*.py")]
            if (n := len(p.read_text().splitlines())) > 600}
    assert not long, f"modules over 600 lines: {long}"
