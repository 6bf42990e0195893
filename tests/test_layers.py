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


def test_estimates_and_the_cli_do_not_load_scipy():
    """scipy is not a dependency: importing scipy.spatial took 0.39 s (half of the first
    estimate(None) of a process), scipy.special 0.25 s, scipy.stats 1 s. The estimates use OpenCV's
    kd-tree (fhgraph.detection.neighbours), closed-form chi-square quantiles and fhgraph.geometry.fdist's
    F quantiles instead. The labelled estimate, the raw-match estimate, F alone, relief="estimate",
    sigma="estimate", the covariances and the summary; then the whole `fhgraph images` CLI."""
    code = ("import sys, fhgraph; from fhgraph.simulate import simulate; sc = simulate(3, sigma=1.0, rng=0); "
            "fhgraph.estimate(sc.x1, sc.x2, None); fhgraph.estimate(sc.x1, sc.x2, None, planes=False); "
            "r = fhgraph.estimate(sc.x1, sc.x2, sc.labels, relief='estimate'); "
            "fhgraph.estimate(sc.x1, sc.x2, sc.labels, sigma='estimate'); "
            "r.covariance_F(); r.summary(); "
            "bad = [m for m in sys.modules if m.startswith('scipy')]; assert not bad, bad[:3]")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=PACKAGE.parent)
    images = PACKAGE / "datasets" / "data" / "corridor" / "images"
    code = ("import sys, runpy; sys.argv = ['fhgraph', 'images', sys.argv[1], sys.argv[2]]\n"
            "try:\n    runpy.run_module('fhgraph.cli', run_name='__main__')\nexcept SystemExit as e:\n"
            "    assert not e.code, e.code\n"
            "bad = [m for m in sys.modules if m.startswith('scipy')]; assert not bad, bad[:3]")
    subprocess.run([sys.executable, "-c", code, str(images / "bt.000.png"), str(images / "bt.004.png")], check=True,
                   cwd=PACKAGE.parent, capture_output=True)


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
