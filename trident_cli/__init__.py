"""trident: model, Lie brackets, gait design and limit-cycle analysis of the double-linked trident snake robot.

The public API is this package's names (``from trident_cli import gait_maps``), listed with their signatures in
docs/api.md.  They are loaded on first use: importing ``trident_cli`` itself stays light, so that the command
line starts fast.  The subpackages are the layers, from the top down: cli > sweep > app > viz > control >
analysis > dynamics > maps > model > core (each imports only from those below it).
"""

from importlib import import_module as _import_module

from trident_cli.core.meta import __version__, use_cache_dir

use_cache_dir()

#: Every public name and the module that defines it.
_API = {
    "trident_cli.model.geometry": ("Geometry", "PAPER_GEOMETRY"),
    "trident_cli.model.gait": ("Gait", "Kappa", "area_rule", "lead_in"),
    "trident_cli.model.kinematics": ("xi_dot", "singularity_margin", "explain_singularity", "SingularPostureError"),
    "trident_cli.model.lie": ("larc", "bracket"),
    "trident_cli.maps.joint_maps": ("gait_maps", "GaitMaps", "analyze_batch", "MapsUnavailable"),
    "trident_cli.dynamics.simulate": ("simulate",),
    "trident_cli.dynamics.general": ("simulate_input", "one_cycle"),
    "trident_cli.dynamics.result": ("SimulationResult",),
    "trident_cli.dynamics.closed_form": ("simulate_closed",),
    "trident_cli.analysis.report": ("analyze_gait", "AnalysisReport"),
    "trident_cli.analysis.stability": ("first_order_equilibria", "nearest_stable", "exact_periodic_orbit"),
    "trident_cli.control.reshape": ("procedure2", "exact_reshape"),
    "trident_cli.control.translate": ("run_goal",),
    "trident_cli.app.scenario": ("load_scenario",),
    "trident_cli.app.translate_run": ("run_translate",),
    "trident_cli.app.reshape_run": ("run_reshape",),
    "trident_cli.app.analyze_run": ("run_analyze",),
    "trident_cli.sweep": ("run_sweep", "load_sweep"),
    "trident_cli.viz.rrd": ("write_recording",),
    "trident_cli.app.paper_figures": ("write_paper_figures",),
}
_HOME = {name: module for module, names in _API.items() for name in names}

__all__ = ["__version__", *_HOME]


def __getattr__(name: str):
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'trident_cli' has no attribute {name!r}")
    value = getattr(_import_module(module), name)
    globals()[name] = value  # once: later lookups do not come here
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
