"""trident: model, Lie brackets, gait design and limit-cycle analysis of the double-linked trident snake robot.

The public API lives in the submodules (import them directly; nothing heavy is imported here so
that the command line starts fast):

* :mod:`trident_cli.geometry`   robot dimensions and body-frame placement of links and wheels
* :mod:`trident_cli.kinematics` A(phi), B(phi), the fields g (Case 1) and h (Case 2), singular postures
* :mod:`trident_cli.lie`        exact Lie brackets and the LARC rank test (eq. (10))
* :mod:`trident_cli.gait`       gaits (eq. (11), (14)), kappa <-> (K1, K2) (eq. (18)), the area rule
* :mod:`trident_cli.simulate`   the fast simulator and its named result
"""

__version__ = "0.1.0"
