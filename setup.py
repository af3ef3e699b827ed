"""ament_python packaging for kiro_hydraulic.

The same tree serves colcon users (a real Jazzy install) and pip users (a virtual environment):

* colcon runs ``setup.py develop/install`` directly, so ``setup.cfg`` puts the console scripts
  into ``lib/kiro_hydraulic`` where ``ros2 run`` looks for them;
* pip builds a wheel, which ignores ``setup.cfg``'s ``install_scripts``; for that case a small
  launcher script per executable is written to ``build/launchers/`` and installed as a data file
  into ``lib/kiro_hydraulic``. They are added only when a wheel is built, so the two ways never
  write the same file.

The executables are ``EXECUTABLES`` of kiro_hydraulic/graph.py (the node graph's one list), read
from the file itself: nothing of the package is imported at build time.

See docs/decisions/0001-packaging.md.
"""

import importlib.util
import os
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "kiro_hydraulic"
HERE = Path(__file__).resolve().parent


def _graph_module():
    """kiro_hydraulic/graph.py loaded on its own (it imports only the standard library)."""
    spec = importlib.util.spec_from_file_location("_kiro_graph", HERE / PACKAGE / "graph.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


# executable name -> "module:function"; one list feeds console scripts and ros2-run launchers.
EXECUTABLES = _graph_module().EXECUTABLES
LAUNCHER = '''#!/usr/bin/env python3
"""ros2-run launcher installed into lib/kiro_hydraulic by pip (see setup.py)."""
import sys

from {module} import {function}

sys.exit({function}())
'''


def write_launchers(directory: str = "build/launchers") -> list[str]:
    """One launcher script per executable in ``directory`` (relative to setup.py); their paths."""
    out = HERE / directory
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, target in EXECUTABLES.items():
        module, function = target.split(":")
        path = out / name
        path.write_text(LAUNCHER.format(module=module, function=function))
        os.chmod(path, 0o755)
        paths.append(f"{directory}/{name}")
    return paths


data_files = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
    (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
    (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
    (f"share/{PACKAGE}/config/matrix", glob("config/matrix/*.yaml")),
    (f"share/{PACKAGE}/config/foxglove", glob("config/foxglove/*.json")),
    (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
    (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
]
if any(cmd in sys.argv for cmd in ("bdist_wheel", "editable_wheel", "dist_info")):
    data_files.append((f"lib/{PACKAGE}", write_launchers()))

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=data_files,
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="kiro_hydraulic developers",
    maintainer_email="dev@kiro-hydraulic.invalid",
    description="Deployment emulation of the KIRO 6-DOF hydraulic manipulator with contact-loss safety.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": [f"{n} = {t}" for n, t in EXECUTABLES.items()]},
)
