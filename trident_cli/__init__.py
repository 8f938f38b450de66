"""trident: model, Lie brackets, gait design and limit-cycle analysis of the double-linked trident snake robot.

The public API lives in the submodules (import them directly; nothing heavy is imported here so
that the command line starts fast):

* :mod:`trident_cli.model.geometry`   robot dimensions and body-frame placement of links and wheels
* :mod:`trident_cli.model.kinematics` A(phi), B(phi), the fields g (Case 1) and h (Case 2), singular postures
* :mod:`trident_cli.model.lie`        exact Lie brackets and the LARC rank test (eq. (10))
* :mod:`trident_cli.model.gait`       gaits (eq. (11), (14)), kappa <-> (K1, K2) (eq. (18)), the area rule
* :mod:`trident_cli.dynamics.simulate`   the simulator (closed-form or general route) and its named result
* :mod:`trident_cli.maps.joint_maps`       the exact one-cycle joint maps in closed form, every exact orbit, the batch engine
* :mod:`trident_cli.analysis.stability`  first-order equilibria, Newton shooting, Floquet multipliers
* :mod:`trident_cli.control`    Procedure 1 (translate) and Procedure 2 / the exact reshape (arrays in, dataclasses out)
* :mod:`trident_cli.app.runs`       the application layer: a scenario in, a named run result out
* :mod:`trident_cli.sweep.runner`      sweeps of the gait space on Dask, to Parquet
* :mod:`trident_cli.viz.record`, :mod:`trident_cli.viz.figures`  Rerun recordings and live streams; publication figures
"""

from trident_cli.core.meta import __version__, use_cache_dir

use_cache_dir()
