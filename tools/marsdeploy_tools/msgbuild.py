"""Message packages the PyPI ROS 2 wheels lack, built from their definitions: ``tf2_msgs``
(``/tf`` and ``/tf_static`` of a recording), so ``mcap replay`` can publish them.

rclpy publishes a topic only with a message class whose package has a compiled type support (the
publisher's type name and RIHS01 type hash come from it; the bytes published can be the recorded
CDR). The Jazzy wheels ship the generators that ROS 2 builds such packages with (rosidl_generator_c
and _py, rosidl_typesupport_c, _fastrtps_c and _introspection_c) with their headers and libraries,
but not ament_cmake, so :func:`build` runs the generators through their Python entry points and
compiles what they write with the system's C and C++ compilers, as a colcon build of the ROS
package would: five shared libraries (``lib<pkg>__rosidl_generator_c.so`` and the rest) and the
Python package with its extension module. The type hash is computed from the definition by
rosidl_generator_type_description, so it is the one of the ROS 2 package (:data:`KNOWN_HASHES`)
and these publishers match a full installation's subscribers.

The definitions are sim_core.interface.ros2msg's (:data:`~sim_core.interface.ros2msg.EMBEDDED`,
verbatim from the ROS 2 Jazzy packages). ``python -m marsdeploy_tools.msgbuild`` (``make`` runs it
after installing the wheels) builds every such package that Python cannot import yet and installs
the libraries into ``<prefix>/lib`` beside the wheels' own (the ROS wheels put that directory on
the library path when Python starts; the C type support finds its Fast DDS and introspection
libraries there at run time) and the Python package into site-packages. A package that Python
imports from elsewhere (a sourced ROS 2 installation) is left alone; one built here before is
rebuilt.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from sim_core.interface import ros2msg

MARKER = "_marsdeploy_msgbuild.json"  # in a package built here: what it was built from
# RIHS01 hashes of the ROS 2 Jazzy packages' types (``ros2 topic info -v`` on a full install)
KNOWN_HASHES = {
    "tf2_msgs/msg/TFMessage": (
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
    ),
}
# the runtime packages the generated code includes and links, besides the message dependencies
RUNTIME = (
    "rcutils",
    "rmw",
    "rosidl_runtime_c",
    "rosidl_runtime_cpp",
    "rosidl_typesupport_interface",
    "rosidl_dynamic_typesupport",
    "rosidl_typesupport_c",
    "rosidl_typesupport_fastrtps_c",
    "rosidl_typesupport_fastrtps_cpp",
    "rosidl_typesupport_introspection_c",
    "fastcdr",
)


FLAGS = ("-shared", "-fPIC", "-O2")
INTROSPECTION_C = ("-lrosidl_typesupport_introspection_c",)
FASTRTPS_C = (
    "-lrosidl_typesupport_fastrtps_c",
    "-lrosidl_typesupport_fastrtps_cpp",
    "-lfastcdr",
    "-lrmw",
)


class BuildError(RuntimeError):
    """A message package could not be generated or compiled (the tool's output says why)."""


def buildable(type_name: str) -> bool:
    """Whether :func:`build` can make ``pkg/msg/Type``'s package (its definition is known)."""
    return type_name in ros2msg.EMBEDDED


def packages() -> dict[str, list[str]]:
    """Package -> its types that are built here (``pkg/msg/Type``)."""
    out: dict[str, list[str]] = {}
    for t in sorted(ros2msg.EMBEDDED):
        out.setdefault(t.split("/")[0], []).append(t)
    return out


def _importable_elsewhere(package: str) -> bool:
    """Python imports ``package`` from a place not built here."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return False
    return not any((Path(d) / MARKER).exists() for d in spec.submodule_search_locations)


def _dependencies(types: list[str]) -> list[str]:
    """The message packages ``types`` need, transitively (their own package left out)."""
    own = {t.split("/")[0] for t in types}
    seen: set[str] = set()
    todo = list(types)
    pkgs: set[str] = set()
    while todo:
        t = todo.pop()
        pkg = t.split("/")[0]
        for dep in ros2msg.dependencies(ros2msg.msg_text(t), pkg):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
                pkgs.add(dep.split("/")[0])
    return sorted(pkgs - own)


def ros_prefix() -> Path:
    """The prefix of the ROS 2 wheels (or installation): ``share``, ``include``, ``lib``."""
    return ros2msg.share_dir("rosidl_generator_c").parent.parent


def _generate(package: str, types: list[str], deps: list[str], src: Path, gen: Path) -> None:
    """Run the generators; ``gen/<generator>/<package>/...``."""
    from rosidl_generator_c.cli import GenerateC
    from rosidl_generator_py.cli import GeneratePython
    from rosidl_typesupport_c.cli import GenerateCTypesupport
    from rosidl_typesupport_fastrtps_c.cli import GenerateFastRTPSCTypesupport
    from rosidl_typesupport_introspection_c.cli import GenerateIntrospectionCTypesupport

    msg_dir = src / "msg"
    msg_dir.mkdir(parents=True)
    files = []
    for t in types:
        name = t.split("/")[-1]
        (msg_dir / f"{name}.msg").write_text(ros2msg.msg_text(t))
        files.append(f"{src}:msg/{name}.msg")
    include = [str(ros2msg.share_dir(d)) for d in deps]
    # the generators find their templates through the ament index
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join([str(ros_prefix()), *filter(None, prefixes)])
    # the wheels register the generators' entry points twice, and it says so for each
    logging.getLogger("rosidl_cli").setLevel(logging.ERROR)
    for cls, name in (
        (GenerateC, "c"),
        (GenerateCTypesupport, "typesupport_c"),
        (GenerateFastRTPSCTypesupport, "fastrtps_c"),
        (GenerateIntrospectionCTypesupport, "introspection_c"),
        (GeneratePython, "py"),
    ):
        with contextlib.redirect_stdout(io.StringIO()):  # a line per file read and written
            cls(name).generate(package, files, include, gen / name / package)
    for t in types:  # the hash a full ROS 2 installation's package has, or these would not match
        expected = KNOWN_HASHES.get(t)
        got = type_hash(gen / "c" / package / "msg" / f"{t.split('/')[-1]}.json", t)
        if expected is not None and got != expected:
            raise BuildError(f"{t}: type hash {got}, the ROS 2 package's is {expected}")


def type_hash(description: Path, type_name: str) -> str:
    """The RIHS01 hash of ``type_name`` in a type description file the generators wrote."""
    d = json.loads(description.read_text())
    return next(h["hash_string"] for h in d["type_hashes"] if h["type_name"] == type_name)


def _compile(argv: list[str]) -> None:
    r = subprocess.run(argv, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"{' '.join(argv[:1])} failed ({r.returncode}):\n{r.stderr[-4000:]}")


def _sources(d: Path, *patterns: str) -> list[str]:
    return sorted(str(p) for pat in patterns for p in d.glob(pat))


def build(
    package: str,
    types: list[str],
    lib_dir: Path,
    python_dir: Path,
    work: Path,
    cc: str = "cc",
    cxx: str = "c++",
) -> list[Path]:
    """Generate and compile ``package`` (``types``: ``pkg/msg/Type``) in ``work``, then install
    its libraries into ``lib_dir`` and its Python package into ``python_dir`` (the package
    directory replaced whole). Returns the installed files."""
    prefix = ros_prefix()
    deps = _dependencies(types)
    gen = work / "gen"
    _generate(package, types, deps, work / "src", gen)
    inc_root = prefix / "include"
    includes = [f"-I{gen / g}" for g in ("c", "fastrtps_c", "introspection_c", "py")]
    includes += [f"-I{inc_root / p}" for p in (*RUNTIME, *deps) if (inc_root / p).is_dir()]
    includes += [f"-I{inc_root}"]  # fastcdr's headers are at the top
    includes += [f"-I{sysconfig.get_paths()['include']}", f"-I{_numpy_include()}"]
    libs = work / "lib"
    libs.mkdir()
    # each library finds its siblings beside it and the wheels' libraries in the prefix
    link = [
        f"-L{libs}",
        f"-L{prefix / 'lib'}",
        "-Wl,-rpath,$ORIGIN",
        f"-Wl,-rpath,{prefix / 'lib'}",
    ]

    def each(kind: str) -> list[str]:  # the same library of every message dependency
        return [f"-l{d}__{kind}" for d in deps]

    base = [*each("rosidl_generator_c"), "-lrosidl_runtime_c", "-lrcutils"]
    own = f"-l{package}__rosidl_generator_c"
    gc, gi = gen / "c" / package / "msg", gen / "introspection_c" / package / "msg"
    gf = gen / "fastrtps_c" / package / "msg"
    steps = [  # (compiler, library, sources, libraries linked), in dependency order
        (cc, "rosidl_generator_c", _sources(gc / "detail", "*.c"), base),
        (
            cc,
            "rosidl_typesupport_introspection_c",
            _sources(gi / "detail", "*.c"),
            [own, *each("rosidl_typesupport_introspection_c"), *INTROSPECTION_C, *base],
        ),
        (
            cxx,
            "rosidl_typesupport_fastrtps_c",
            _sources(gf / "detail", "*.cpp"),
            [own, *each("rosidl_typesupport_fastrtps_c"), *FASTRTPS_C, *base],
        ),
        (
            cxx,
            "rosidl_typesupport_c",
            _sources(gen / "typesupport_c" / package / "msg", "*.cpp"),
            [own, "-lrosidl_typesupport_c", *base],
        ),
        (
            cc,
            "rosidl_generator_py",
            _sources(gen / "py" / package / "msg", "*_s.c"),
            [own, f"-l{package}__rosidl_typesupport_c", *each("rosidl_generator_py"), *base],
        ),
    ]
    for compiler, kind, sources, deplibs in steps:
        if not sources:
            raise BuildError(f"{package}: the {kind} generator wrote no sources")
        std = ["-std=c++17"] if compiler == cxx else []
        out = libs / f"lib{package}__{kind}.so"
        _compile([compiler, *std, *FLAGS, *includes, *sources, "-o", str(out), *link, *deplibs])
    # the Python package: the generated modules and the extension module rclpy imports the type
    # support through (rosidl_generator_py.import_type_support: <pkg>_s__rosidl_typesupport_c),
    # which finds the libraries where they are installed
    pkg = work / "python" / package
    shutil.copytree(gen / "py" / package / "msg", pkg / "msg", ignore=shutil.ignore_patterns("*.c"))
    (pkg / "__init__.py").write_text("")
    ext = pkg / f"{package}_s__rosidl_typesupport_c{sysconfig.get_config_var('EXT_SUFFIX')}"
    entry = gen / "py" / package / f"_{package}_s.ep.rosidl_typesupport_c.c"
    installed_link = [f"-L{libs}", f"-L{prefix / 'lib'}", f"-Wl,-rpath,{lib_dir.resolve()}"]
    installed_link += [f"-Wl,-rpath,{prefix / 'lib'}"]
    ext_libs = [f"-l{package}__rosidl_generator_py", f"-l{package}__rosidl_typesupport_c"]
    ext_libs += ["-lrosidl_typesupport_c", "-lrmw", *base]
    _compile([cc, *FLAGS, *includes, str(entry), "-o", str(ext), *installed_link, *ext_libs])
    (pkg / MARKER).write_text(
        json.dumps({"types": {t: ros2msg.msg_text(t) for t in types}, "libraries": str(lib_dir)})
    )
    return _install(package, libs, pkg, lib_dir, python_dir)


def _install(package: str, libs: Path, pkg: Path, lib_dir: Path, python_dir: Path) -> list[Path]:
    """Copy the built libraries into ``lib_dir`` (each under a temporary name, then renamed) and
    put the package directory in ``python_dir`` in place of one built here before."""
    lib_dir.mkdir(parents=True, exist_ok=True)
    python_dir.mkdir(parents=True, exist_ok=True)
    target = python_dir / package
    if target.exists() and not (target / MARKER).exists():
        raise BuildError(f"'{target}' exists and was not built here; not replaced")
    installed = []
    for lib in sorted(libs.glob("*.so")):
        tmp = lib_dir / f".{lib.name}.tmp"
        shutil.copy2(lib, tmp)
        os.replace(tmp, lib_dir / lib.name)
        installed.append(lib_dir / lib.name)
    staged = python_dir / f".{package}.tmp"
    shutil.rmtree(staged, ignore_errors=True)
    shutil.copytree(pkg, staged)
    if target.exists():
        shutil.rmtree(target)
    os.replace(staged, target)
    installed += sorted(p for p in target.rglob("*") if p.is_file())
    return installed


def _numpy_include() -> str:
    import numpy

    return numpy.get_include()


def build_missing(
    lib_dir: Path | None = None, python_dir: Path | None = None, keep: Path | None = None
) -> dict[str, list[Path]]:
    """Build and install every package of :func:`packages` that Python does not import from
    elsewhere; defaults: the wheels' ``<prefix>/lib`` and this interpreter's site-packages.
    ``keep``: the working directory (else a temporary one, removed)."""
    lib_dir = lib_dir or ros_prefix() / "lib"
    python_dir = python_dir or Path(sysconfig.get_paths()["purelib"])
    for tool in ("cc", "c++"):
        if shutil.which(tool) is None:
            raise BuildError(f"no '{tool}' compiler on PATH (Debian: apt-get install g++)")
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        raise BuildError("no Python headers (Python.h) for this interpreter (python3-dev)")
    done = {}
    for package, types in packages().items():
        if _importable_elsewhere(package):
            continue
        with tempfile.TemporaryDirectory(prefix=f"msgbuild-{package}-") as tmp:
            work = keep / package if keep else Path(tmp)
            if keep:
                shutil.rmtree(work, ignore_errors=True)
                work.mkdir(parents=True)
            done[package] = build(package, types, lib_dir, python_dir, work)
    return done


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m marsdeploy_tools.msgbuild",
        description="build the message packages the ROS 2 wheels lack (tf2_msgs) and install "
        "them beside the wheels",
    )
    p.add_argument("--lib-dir", type=Path, help="where the libraries go (default <prefix>/lib)")
    p.add_argument("--python-dir", type=Path, help="where the package goes (default site-packages)")
    p.add_argument("--keep", type=Path, metavar="DIR", help="keep the generated sources here")
    a = p.parse_args(argv)
    try:
        done = build_missing(a.lib_dir, a.python_dir, a.keep)
    except BuildError as exc:
        print(f"msgbuild: error: {exc}", file=sys.stderr)
        return 1
    for package, files in done.items():
        print(f"built {package}: {len(files)} files ({files[0].parent}, ...)")
    for package in packages():
        if package not in done:
            print(f"{package}: already importable, left alone")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
