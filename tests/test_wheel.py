"""The built wheel, installed as a user installs it (not editable, no source tree on the path),
runs the sim stack (issue 20 item 1).

The wheel is built from a copy of the tree with this environment's setuptools (no build
isolation, so nothing is downloaded) and installed with ``--no-deps`` into a fresh venv. That
venv gets this environment's site-packages as a path entry *after* its own, for the
dependencies: what the wheel brings (tdacm, services, schemas, the data files) comes from the
wheel, and the dependencies are the ones the rest of the suite tested (the lower bounds in CI).
Then, from an empty directory, ``tdacm init`` writes the shipped ``deploy/`` and
``tdacm up deploy/sim.yaml`` runs the stack until the loop's topics flow.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
import tomllib
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest
from packaging.requirements import Requirement

from services.recorder.logtools import log_info
from tests.support.procs import REPO, Proc, free_port

SHIPPED = ("tdacm", "services", "schemas")
NOT_SHIPPED_SUFFIXES = (".pyc", ".md")
"""Source-tree files the wheel leaves out: bytecode, and the folders' READMEs."""
SOURCES = ("pyproject.toml", "README.md", "LICENSE", *SHIPPED, "deploy")
"""What the build reads (the readme and the licence are part of the metadata)."""
DATA = "share/tdacm/deploy"
FLOWING = ("camera/image", "vision/lines", "force/wrench", "arm/cmd", "vehicle/cmd",
           "controller/status", "safety/state")
"""The closed loop: the sim renders, vision sees lines, the controller commands, safety rules."""
FLOW_TIMEOUT_S = 180.0
"""The stack's start on a shared 2-core box."""
WARM = ("import numpy as np\n"
        "from tdacm.model import CoupledSystem, Inputs, SimParams\n"
        "system = CoupledSystem(SimParams.preset('seed'))\n"
        "state = system.step(system.initial_state(), Inputs(arm_values=np.full(4, 1.0)))\n"
        "system.observe(state)\n"
        "system.camera_jacobian(state)\n")
"""The model's numba kernels, compiled and cached by the installed package (tests/conftest.py)."""


def _tree_files(root: Path) -> set[str]:
    return {str(f.relative_to(root)) for f in root.rglob("*")
            if f.is_file() and "__pycache__" not in f.parts
            and not f.name.endswith(NOT_SHIPPED_SUFFIXES)}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(path, src / name)
    out = tmp_path_factory.mktemp("dist")
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                          "--no-index", "-q", "-w", str(out), str(src)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    (whl,) = out.glob("tdacm-*.whl")
    return whl


def test_the_wheel_carries_every_shipped_file_and_the_declared_requirements(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        (meta_name,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        meta = Parser().parsestr(z.read(meta_name).decode())
    data_dir = meta_name.split(".dist-info/")[0] + ".data/data/"
    missing = [f"{root}/{f}" for root in SHIPPED for f in _tree_files(REPO / root)
               if f"{root}/{f}" not in names]
    missing += [f"deploy/{f}" for f in _tree_files(REPO / "deploy")
                if f"{data_dir}{DATA}/{f}" not in names]
    assert not missing, f"not in the wheel (pyproject.toml package-data / data-files): {missing}"
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    declared = {str(Requirement(r)) for r in project["dependencies"]}
    in_wheel = {str(Requirement(r)) for r in meta.get_all("Requires-Dist", [])
                if "extra ==" not in r}
    assert in_wheel == declared
    assert set(meta.get_all("Provides-Extra", [])) == set(project["optional-dependencies"])


def _venv_with_the_wheel(wheel: Path, root: Path) -> Path:
    """A fresh venv holding the wheel alone; the dependencies come from this environment."""
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=120)
    res = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"),
                          "install", "--no-deps", "--no-index", "-q", str(wheel)],
                         capture_output=True, text=True, timeout=300, env=_clean_env())
    assert res.returncode == 0, res.stdout + res.stderr
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c",
                                "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # a plain path entry: this environment's .pth files (its editable tdacm) are not processed
    deps = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    (site / "zz_test_dependencies.pth").write_text("\n".join([*deps, *_pth_dirs(deps)]) + "\n")
    _seed_numba_cache(site)
    return venv


def _seed_numba_cache(site: Path) -> None:
    """Copy the tree's numba cache (compiled by tests/conftest.py) beside the installed sources.

    Numba stamps its on-disk cache with the source file: a hash of its bytes (0.61 and later)
    or its mtime and size (0.60, the lower bound). An installed module whose source is the
    tree's byte for byte, given the tree's mtime, loads the tree's kernels instead of compiling
    them again in the sim, controller and safety processes: two to three minutes of this test
    on two cores. A module the wheel lacks still fails at import, and a changed one recompiles."""
    by_module: dict[Path, list[Path]] = {}
    for root in SHIPPED:
        for cached in (REPO / root).rglob("__pycache__/*.nb[ic]"):
            src = cached.parent.parent / (cached.name.split(".")[0] + ".py")
            by_module.setdefault(src, []).append(cached)
    for src, files in by_module.items():
        installed = site / src.relative_to(REPO)
        if not (installed.exists() and installed.read_bytes() == src.read_bytes()):
            continue
        st = src.stat()
        os.utime(installed, ns=(st.st_atime_ns, st.st_mtime_ns))
        (installed.parent / "__pycache__").mkdir(exist_ok=True)
        for cached in files:
            shutil.copy2(cached, installed.parent / "__pycache__" / cached.name)


def _pth_dirs(site_dirs: dict[str, None]) -> list[str]:
    """The folders that the dependencies' own .pth files add to the path (rerun-sdk 0.25's
    ``rerun_sdk.pth`` puts its ``rerun`` package there): their plain path lines, not the import
    lines (this environment's editable tdacm is one) and no folder that holds a tdacm package
    (an older editable install's path line)."""
    out: list[str] = []
    for d in site_dirs:
        for pth in sorted(Path(d).glob("*.pth")):
            for line in pth.read_text().splitlines():
                line = line.strip()
                if not line or line.startswith(("#", "import ", "import\t")):
                    continue
                path = (Path(d) / line).resolve()
                if path.is_dir() and not any((path / p).exists() for p in SHIPPED):
                    out.append(str(path))
    return out


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(extra)
    return env


@pytest.mark.slow
@pytest.mark.timeout(900)  # the installed package compiles its numba kernels (tests/conftest.py)
def test_the_installed_wheel_runs_the_sim_stack(wheel: Path, tmp_path: Path) -> None:
    venv = _venv_with_the_wheel(wheel, tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    tdacm = str(venv / "bin" / "tdacm")
    env = _clean_env()
    where = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import tdacm, services, schemas; print(tdacm.__file__, "
                            "services.__file__, schemas.__file__)"],
                           capture_output=True, text=True, cwd=work, env=env)
    assert where.returncode == 0, where.stderr
    assert all(p.startswith(str(venv)) for p in where.stdout.split()), where.stdout
    version = subprocess.run([tdacm, "--version"], capture_output=True, text=True, cwd=work,
                             env=env, timeout=60)
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert version.stdout.strip() == f"tdacm {project['version']}", version
    init = subprocess.run([tdacm, "init"], capture_output=True, text=True, cwd=work, env=env,
                          timeout=60)
    assert init.returncode == 0, init.stderr
    assert str(venv / DATA) in init.stdout  # from the wheel's data, not this checkout
    assert _tree_files(work / "deploy") == _tree_files(REPO / "deploy")
    check = subprocess.run([tdacm, "up", "deploy/sim.yaml", "--check"], capture_output=True,
                           text=True, cwd=work, env=env, timeout=120)
    assert check.returncode == 0 and "all valid" in check.stdout, check.stdout + check.stderr

    # the installed kernels compile once here, as tests/conftest.py does for the tree, instead
    # of in the sim, controller and safety processes at once
    subprocess.run([str(venv / "bin" / "python"), "-c", WARM], cwd=work, env=env, check=True,
                   timeout=600)
    port = free_port()
    env = _clean_env(TDACM_PORT=str(port), TDACM_REC_DIR=str(work / "runs"))
    up = Proc([tdacm, "up", "deploy/sim.yaml", "--for", str(FLOW_TIMEOUT_S + 60)], env=env,
              cwd=work)
    try:
        deadline = time.monotonic() + FLOW_TIMEOUT_S
        rates: dict[str, float] = {}
        while time.monotonic() < deadline and up.alive():
            res = subprocess.run([tdacm, "topics", "--connect", f"tcp/127.0.0.1:{port}", "--json",
                                  "--duration", "2"], capture_output=True, text=True, cwd=work,
                                 env=_clean_env(), timeout=60)
            if res.returncode == 0:
                rates = {r["topic"]: r["rate_hz"] for r in json.loads(res.stdout)}
            if all(rates.get(t, 0.0) > 0.0 for t in FLOWING):
                break
        missing = [t for t in FLOWING if rates.get(t, 0.0) <= 0.0]
        assert not missing, f"not flowing: {missing}; seen {rates}\n{up.output()[-3000:]}"
    finally:
        up.signal(signal.SIGTERM)
        rc = up.wait(60)
    out = up.output()
    assert rc == 0 and "all services stopped cleanly" in out, out[-3000:]
    (run,) = (work / "runs").glob("sim_*.mcap")  # the recorder of the wheel's stack wrote it
    counts = {ti.topic: ti.count for ti in log_info(run).topics}
    assert all(counts.get(t, 0) > 0 for t in FLOWING), counts
