"""The robot and its kinematics (eq. (1)-(8)): geometry, forward-mode autodiff, Lie brackets and LARC, gaits."""
