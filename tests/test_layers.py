"""The layer order of DESIGN.md, enforced: no module imports a stage above its own.

CLI -> viewer -> pipelines -> integrators/caches/prt -> accel/scene -> device/kernels, with the
low-level helpers placed explicitly: ``core`` (kernel wrappers and their numpy references) and
``selfcheck`` (the registry every kernel module adds its check to) belong to the device/kernels
stage; ``imageio`` (file formats, the lat-long convention, atomic writes) sits below everything
and imports nothing of the package. Within a stage only the edges in WITHIN are allowed, so that
no two units import each other. Imports inside functions count (a lazy import is still a
dependency), and so do module paths written as strings for ``importlib`` (registries).
"""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Top stage first. A unit is a folder under pyclrender/ (or a top-level module there); the
# installed pyclrender.compression, .scenes and .kernels are their own units.
STAGES = [
    ("cli", {"(root)", "__main__", "api", "cli"}),
    ("viewer", {"viewer"}),
    ("pipelines", {"relight", "animation", "distributed", "glossy", "benchmarks"}),
    ("integrators/caches/prt", {"integrators", "cache", "prt", "compression"}),
    ("accel/scene", {"accel", "scene", "scenes"}),
    ("device/kernels", {"device", "selfcheck", "core", "kernels"}),
    ("helpers", {"imageio"}),
]
WITHIN = {
    ("__main__", "cli"), ("cli", "(root)"), ("(root)", "api"),
    ("benchmarks", "glossy"),               # bench glossy composes images as render does
    ("benchmarks", "relight"),              # bench relight times the relighting session
    ("benchmarks", "animation"),            # bench dti measures animation relighting
    ("benchmarks", "distributed"),          # bench scale times the Dask workers
    ("distributed", "animation"),           # the DTI tensor's explored rows on Dask workers
    ("cache", "integrators"),               # caches fill records by the integrators' kernels
    ("prt", "compression"),                 # compress runs LPCA
    ("scenes", "scene"),                    # built-in scenes are made with the scene builder
    ("core", "device"), ("core", "selfcheck"), ("selfcheck", "device"),
    ("device", "kernels"),                  # programs are built from the installed kernels
}
# Known departures, each with the reason; the test fails when one disappears, so that the list
# shrinks as they are fixed.
KNOWN = {
    ("compression", "benchmarks"): "compression/bench.py is a benchmark; it moves to benchmarks/",
    ("selfcheck", "core"): "the selfcheck runner imports, by name at run time, the modules that "
                           "register checks (those modules import only its `check` decorator)",
    ("selfcheck", "accel"): "as above", ("selfcheck", "integrators"): "as above",
    ("selfcheck", "compression"): "as above", ("selfcheck", "prt"): "as above",
    ("selfcheck", "cache"): "as above",
}
MODULE_STRING = re.compile(r"^pyclrender\.([A-Za-z_]\w*)(\.[A-Za-z_]\w*)*(:\w+)?$")
SOURCES = {"pyclrender": "pyclrender", "compression": "compression", "scenes": "scenes",
           "kernels": "kernels"}


def stage_of(unit: str) -> int:
    for i, (_, units) in enumerate(STAGES):
        if unit in units:
            return i
    raise AssertionError(f"unit {unit!r} is in no stage of tests/test_layers.py: place it")


def module_parts(path: Path) -> list:
    """["pyclrender", ...] for a file of the source tree (compression/x.py -> pyclrender.
    compression.x; a package's __init__.py keeps "__init__")."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return parts if parts[0] == "pyclrender" else ["pyclrender"] + parts


def unit_of(parts: list) -> str:
    """The unit of a module path: its folder (or top-level module) under pyclrender."""
    return "(root)" if parts[1:] in ([], ["__init__"]) else parts[1]


def subunits() -> set:
    return ({p.name for p in (ROOT / "pyclrender").iterdir() if p.is_dir()}
            | {p.stem for p in (ROOT / "pyclrender").glob("*.py")} | set(SOURCES) - {"pyclrender"})


def imported_units(text: str, parts: list):
    """(unit, line, what) for every pyclrender module the source ``text`` of the module at
    ``parts`` imports, or names as a string for importlib."""
    package = parts[:-1]
    names = subunits()
    for node in ast.walk(ast.parse(text)):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                mod = package[:len(package) - (node.level - 1)] + (
                    node.module.split(".") if node.module else [])
            else:
                mod = (node.module or "").split(".")
            if mod == ["pyclrender"]:    # "from pyclrender import x" / "from .. import x"
                targets = [["pyclrender", a.name] if a.name in names else ["pyclrender"]
                           for a in node.names]
            elif mod[:1] == ["pyclrender"]:
                targets = [mod]
        elif isinstance(node, ast.Import):
            targets = [a.name.split(".") for a in node.names if a.name.split(".")[0] ==
                       "pyclrender"]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            m = MODULE_STRING.match(node.value)
            if m:
                targets = [["pyclrender", m.group(1)]]
        for t in targets:
            yield unit_of(t), getattr(node, "lineno", 0), ".".join(t)


def edges() -> dict:
    """(importer unit, imported unit) -> ["file:line module", ...] across the source tree."""
    found = {}
    for top in SOURCES:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = module_parts(path)
            src = unit_of(parts)
            for dst, line, what in imported_units(path.read_text(), parts):
                if dst != src:
                    found.setdefault((src, dst), []).append(
                        f"{path.relative_to(ROOT)}:{line} {what}")
    return found


def test_no_import_goes_up_a_stage_or_sideways_off_the_declared_edges():
    bad = []
    found = edges()
    for (src, dst), where in sorted(found.items()):
        s, d = stage_of(src), stage_of(dst)
        allowed = d > s or (d == s and (src, dst) in WITHIN)
        if not allowed and (src, dst) not in KNOWN:
            bad.append(f"{src} ({STAGES[s][0]}) imports {dst} ({STAGES[d][0]}): {where[0]}"
                       + (f" and {len(where) - 1} more" if len(where) > 1 else ""))
    assert not bad, "imports against DESIGN.md's layer order:\n" + "\n".join(bad)
    gone = sorted(k for k in KNOWN if k not in found)
    assert not gone, f"fixed, so remove from KNOWN in tests/test_layers.py: {gone}"


def test_the_within_stage_edges_form_no_cycle():
    graph = {}
    for a, b in WITHIN:
        graph.setdefault(a, set()).add(b)

    def reaches(a, b, seen=()):
        return any(n == b or (n not in seen and reaches(n, b, seen + (n,)))
                   for n in graph.get(a, ()))
    assert not [e for e in WITHIN if reaches(e[1], e[0])]


def test_the_checker_sees_imports_of_every_kind():
    """An upward relative import, a lazy absolute one and a registry string are all found."""
    text = ("from ..integrators import glossy\n"
            "from . import camera\n"
            "def f():\n    import pyclrender.cli.render\n"
            "TARGET = 'pyclrender.prt.mesh:load_prt_mesh'\n")
    found = {u for u, _, _ in imported_units(text, ["pyclrender", "scene", "probe"])}
    assert found == {"integrators", "scene", "cli", "prt"}
