"""The one package that builds GTSAM factors and graphs: keys, models, noise, factors, links, problems, solving.

Layers inside it point one way: ``keys`` and ``noise`` (no dependencies), ``factors`` and ``links``
(thin ``gtsam.CustomFactor`` wrappers over :mod:`fhgraph.geometry`), ``models`` (the two-view
models, which choose their factors), ``problem`` (a pair's data, model, noise and gauge as a graph)
and ``solve`` (Levenberg-Marquardt).
"""
