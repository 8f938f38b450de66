"""Loading a scenario for a command, and the paths a run writes to (checked before anything runs)."""

from __future__ import annotations

import re
from pathlib import Path

from trident_cli.core.errors import InvalidInput

#: The largest number of cycles a run may be asked for (gait.cycles and --cycles alike).
MAX_CYCLES = 1_000_000


def load(path: Path | None, command: str):
    """The scenario of ``path`` (default: the shipped one of ``command``) for ``command``.

    A file that names no mode (no ``mode``, no ``[translate]``/``[reshape]`` table) runs in the mode of
    the command; one that names another mode is refused.
    """
    from trident_cli.app import scenario as scn

    default = scn.DEFAULT_TRANSLATE if command != "reshape" else scn.DEFAULT_RESHAPE
    where = path if path is not None else scn.default_scenario_path(default)
    sc = scn.load_scenario(where, command=command)
    if command in ("translate", "reshape") and sc.mode != command:
        raise scn.ScenarioError(
            f'{where}: this is a {sc.mode} scenario (mode = "{sc.mode}"); run `trident '
            f"{sc.mode}` on it, or change its mode."
        )
    return sc


def check_cycles(cycles: int | None) -> None:
    """``--cycles``: the same bounds as ``gait.cycles``."""
    if cycles is not None and not 1 <= cycles <= MAX_CYCLES:
        raise InvalidInput(
            f"--cycles {cycles}: give a whole number of cycles from 1 to {MAX_CYCLES:,} "
            "(the same bound as gait.cycles)."
        )


def default_output(out: Path | None, name: str, suffix: str = ".rrd") -> Path:
    """``out``, or by default ``recordings/<name><suffix>`` (the name made safe for a file name)."""
    if out is not None:
        return Path(out)
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._")[:100] or "scenario"
    return Path("recordings") / f"{safe}{suffix}"


def output_path(out: Path | None, name: str, suffix: str = ".rrd", option: str = "--out") -> Path:
    """Check, before anything runs, that the output can be written (:func:`trident_cli.app.outputs.check_output`:
    a new path or an existing regular file, a UTF-8 name that fits the file system with its temporary name, in a
    folder that exists or can be made and takes new files).  Default: ``recordings/<name><suffix>``.  Returns
    the path to write (a final symlink followed).  Raises :class:`~trident_cli.core.errors.InvalidInput`."""
    from trident_cli.app.outputs import Output, check_output

    what = "recording" if suffix == ".rrd" else "figure" if option == "--figure" else "output"
    return check_output(
        Output(
            path=default_output(out, name, suffix),
            option=option,
            what=what,
            fix="Or pass --no-record." if suffix == ".rrd" else "",
        )
    )
