"""The layering rules of docs/architecture.md, checked on the source (every import, including
those inside functions):

* ``sim_core`` imports neither ROS (rclpy, message packages) nor ``marsdeploy_ros`` nor
  ``marsdeploy_tools``: the layers above find it, never the other way round;
* ``sim_core.interface`` (the vocabulary) imports nothing else of ``sim_core``;
* ``marsdeploy_tools`` and ``marsdeploy_ros`` do not import each other;
* no module imports a private module of another package (``pkg._private``);
* no two modules import each other, directly or round a longer circle.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {  # import name -> source folder
    "sim_core": ROOT / "sim_core",
    "marsdeploy_tools": ROOT / "tools" / "marsdeploy_tools",
    "marsdeploy_ros": ROOT / "ros2_ws" / "src" / "marsdeploy_ros" / "marsdeploy_ros",
}
ROS = (
    "rclpy",
    "rosidl",
    "rosgraph_msgs",
    "std_msgs",
    "sensor_msgs",
    "nav_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "visualization_msgs",
    "builtin_interfaces",
    "rcl_interfaces",
    "ament_index_python",
)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = [pkg, *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Absolute names of every module ``name`` imports (``from x import y``: x.y if it is a
    module of ours, else x)."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                head = base[: len(base) - node.level + 1]
                mod = ".".join(head + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod == "__future__":
                continue
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in MODULES]
            found.update(subs or [mod])
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _under(mod: str, top: str) -> bool:
    return mod == top or mod.startswith(top + ".")


@pytest.mark.parametrize("name", sorted(n for n in MODULES if _under(n, "sim_core")))
def test_sim_core_imports_nothing_above_it(name):
    bad = [
        m
        for m in GRAPH[name]
        if any(_under(m, top) for top in ("marsdeploy_ros", "marsdeploy_tools", *ROS))
    ]
    assert not bad, f"{name} imports {bad}"


def test_the_vocabulary_stands_alone():
    for name in (n for n in MODULES if _under(n, "sim_core.interface")):
        bad = [
            m for m in GRAPH[name] if _under(m, "sim_core") and not _under(m, "sim_core.interface")
        ]
        assert not bad, f"{name} imports {bad}"


def test_tools_and_ros_nodes_do_not_import_each_other():
    for name, imported in GRAPH.items():
        for a, b in (
            ("marsdeploy_tools", "marsdeploy_ros"),
            ("marsdeploy_ros", "marsdeploy_tools"),
        ):
            if _under(name, a):
                bad = [m for m in imported if _under(m, b)]
                assert not bad, f"{name} imports {bad}"


def test_no_private_modules_of_other_packages():
    for name, imported in GRAPH.items():
        own = name.split(".")[0]
        bad = [
            m
            for m in imported
            if not _under(m, own)
            and any(p.startswith("_") and not p.startswith("__") for p in m.split(".")[1:])
        ]
        assert not bad, f"{name} imports private {bad}"


def test_no_import_circles():
    ours = {n: {m for m in deps if m in MODULES and m != n} for n, deps in GRAPH.items()}
    # a package's __init__ re-exporting its modules is not a circle: leave __init__ edges out
    # of the modules it contains
    for n in ours:
        ours[n] = {m for m in ours[n] if not (MODULES[m].name == "__init__.py" and _under(n, m))}
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in ours[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(ours):
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


def test_the_checker_sees_imports():
    """The rules above pass for the right reason: the checker finds real edges."""
    assert "sim_core.interface.contract" in GRAPH["sim_core.recording"]
    assert "sim_core.interface.names" in GRAPH["sim_core.evaluation"]
    assert any(_under(m, "rclpy") for m in GRAPH["marsdeploy_ros.qos"])


def test_the_formatter_is_on():
    """At most a handful of ``# fmt: skip`` markers, each on an aligned table."""
    marked = [
        f"{path.relative_to(ROOT)}:{k}"
        for path in MODULES.values()
        for k, line in enumerate(path.read_text().splitlines(), 1)
        if line.rstrip().endswith("# fmt: skip")
    ]
    assert len(marked) <= 10, marked


def test_the_entry_points_are_imported_when_named():
    """sim_core's entry points (its __all__) are its modules' own objects, imported when first
    named: a process that reads only the interface or the configuration (the recorder node)
    imports neither numba nor scipy's solvers, the command line neither until a command runs a
    simulation, and a simulation none of scipy's solvers."""
    import subprocess
    import sys

    import sim_core

    for name in sim_core.__all__:
        module = __import__(f"sim_core.{sim_core._EXPORTS[name]}", fromlist=[name])
        assert getattr(sim_core, name) is getattr(module, name), name
    probe = (
        "import sys, {m}; heavy = ['numba', 'scipy.optimize', 'scipy.integrate'];"
        "print(*[h for h in heavy if h in sys.modules])"
    )
    lean = {
        "sim_core.interface.mcap_writer, sim_core.interface.streams, sim_core.config": "",
        "sim_core.cli": "",  # the commands import what they run (graph and fsil no numba)
        "marsdeploy_ros.monitor_node": "",  # its evaluation a sample at a time (RunningExtrema)
        "sim_core.simulation": "numba",
        # a whole run, its events located (sim_core.brent), needs none of scipy's solvers
        "sim_core.simulation; sim_core.simulation.simulate(sim_core.config.load_config())": (
            "numba"
        ),
    }
    for modules, expected in lean.items():
        out = subprocess.run(
            [sys.executable, "-c", probe.format(m=modules)],
            capture_output=True,
            text=True,
            check=True,
        )
        assert out.stdout.split() == expected.split(), (modules, out.stdout)
