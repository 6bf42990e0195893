"""The package's layers: the pure-numpy core imports without gtsam or OpenCV, and nothing imports in a cycle."""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "fhgraph"


def test_the_geometry_core_and_the_package_import_without_gtsam_or_opencv():
    code = ("import sys, fhgraph, fhgraph.geometry, fhgraph.geometry.relief, fhgraph.geometry.degeneracy; "
            "bad = [m for m in ('gtsam', 'cv2') if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=PACKAGE.parent)


def test_estimates_do_not_load_scipy_stats():
    """scipy.stats takes about 1 s to import (1.0 of the 1.24 s of fhgraph.refine's imports): the
    estimates use closed-form chi-square quantiles and scipy.special's inverse F distribution instead,
    which took `fhgraph images` from 2.2 to 1.5 s (the whole process)."""
    code = ("import sys, fhgraph; from fhgraph.simulate import simulate; sc = simulate(3, sigma=1.0, rng=0); "
            "fhgraph.estimate(sc.x1, sc.x2, None); r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, relief='estimate'); "
            "r.covariance_F(); r.summary(); "
            "bad = [m for m in sys.modules if m.startswith('scipy.stats')]; assert not bad, bad[:3]")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=PACKAGE.parent)


def _imports():
    """Module -> the fhgraph modules it imports (relative imports, function-level ones included)."""
    mods = {}
    for p in PACKAGE.rglob("*.py"):
        m = ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts)
        mods[m[: -len(".__init__")] if m.endswith(".__init__") else m] = p
    edges = {m: set() for m in mods}
    for m, p in mods.items():
        pkg = p.name == "__init__.py"
        for n in ast.walk(ast.parse(p.read_text())):
            if isinstance(n, ast.ImportFrom) and n.level:
                base = m.split(".") if pkg else m.split(".")[:-1]
                base = base[: len(base) - (n.level - 1)]
                target = ".".join(base + ([n.module] if n.module else []))
                for a in n.names:
                    full = f"{target}.{a.name}"
                    dst = full if full in mods else target
                    if dst in mods and dst != m and not m.startswith(dst + "."):
                        edges[m].add(dst)
    return edges


def test_no_import_cycles_and_geometry_imports_only_geometry():
    edges = _imports()
    state, cycles = {}, []

    def visit(u, stack):
        state[u] = 1
        for v in sorted(edges[u]):
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v, stack + [v])
        state[u] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert not cycles, cycles[:3]
    for m, deps in edges.items():
        if m.startswith("fhgraph.geometry"):
            assert all(d.startswith("fhgraph.geometry") for d in deps), (m, deps)
        if m.startswith("fhgraph.detection"):
            assert not any(d.startswith(("fhgraph.graph", "fhgraph.refine", "fhgraph.api")) for d in deps), (m, deps)
