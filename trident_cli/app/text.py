"""Numbers in messages and reports: the one formatting of the package (a message and a table say the same)."""


def num(x: float, digits: int = 4) -> str:
    """A number for a report: fixed point when readable, else scientific (never 300 digits)."""
    x = float(x)
    if abs(x) >= 1e6:
        return f"{x:.{digits}e}"
    return f"{x:.{digits}f}"


def fmt_vec(v, digits: int = 4) -> str:
    """``[a, b, c]`` with :func:`num`."""
    return "[" + ", ".join(num(x, digits) for x in v) + "]"
