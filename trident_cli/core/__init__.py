"""The ground floor: statuses and errors, the version and numba's cache folder, the compile notice, the DOP853
tableau."""
