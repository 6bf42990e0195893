"""Old import path of the factor builders: see :mod:`fhgraph.graph` (factors, links, keys)."""

from .graph.factors import *  # noqa: F401,F403
from .graph.factors import __all__ as _factors_all
from .graph.keys import Keys  # noqa: F401
from .graph.links import *  # noqa: F401,F403
from .graph.links import __all__ as _links_all

__all__ = ["Keys", *_factors_all, *_links_all]
