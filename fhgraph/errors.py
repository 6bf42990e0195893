"""Exception types of fhgraph."""

__all__ = ["DegenerateError"]


class DegenerateError(ValueError):
    """The data do not determine what was asked for (e.g. F from points on one plane).

    The message says what is degenerate and what the user can do instead.
    """
