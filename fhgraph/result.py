"""Old import path of the result types: see :mod:`fhgraph.results`."""

from .results import HomographyResult, Status, TwoViewResult

__all__ = ["HomographyResult", "Status", "TwoViewResult"]
