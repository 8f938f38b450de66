"""Start-up: what the commands import (the timings themselves are measured in bench/bench_startup.py,
never asserted in tests)."""

from __future__ import annotations


def test_translate_and_analyze_import_neither_numba_nor_scipy_integrate():
    import subprocess
    import sys
    from pathlib import Path

    fig5 = str(Path(__file__).resolve().parents[1] / "scenarios" / "paper_fig5_hinge_convergence.toml")
    code = (
        "import sys, io, contextlib\n"
        "from trident_cli import cli\n"
        "for argv in (['trident', 'translate', '--no-record', '--json'], ['trident', 'analyze', '--json'],\n"
        f"             ['trident', 'analyze', {fig5!r}, '--json']):\n"
        "    sys.argv = argv\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        try:\n"
        "            cli.main()\n"
        "        except SystemExit as e:\n"
        "            assert e.code == 0, e.code\n"
        "heavy = ('numba', 'scipy.integrate', 'rerun', 'matplotlib', 'dask', 'pyarrow')\n"
        "bad = [m for m in heavy if m in sys.modules]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_help_imports_neither_numpy_nor_the_scenario_model():
    import subprocess
    import sys

    code = (
        "import sys, io, contextlib\n"
        "sys.argv = ['trident', '--help']\n"
        "from trident_cli import cli\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    try:\n"
        "        cli.main()\n"
        "    except SystemExit:\n"
        "        pass\n"
        "assert 'translate' in out.getvalue()\n"
        "print([m for m in ('numpy', 'pydantic', 'numba', 'scipy', 'rich.markdown') if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
