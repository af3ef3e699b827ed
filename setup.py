"""ament_python packaging for kiro_hydraulic.

The same tree serves colcon users (a real Jazzy install) and pip users (a virtual environment):

* colcon runs ``setup.py develop/install`` directly, so ``setup.cfg`` puts the console scripts
  into ``lib/kiro_hydraulic`` where ``ros2 run`` looks for them;
* pip builds a wheel, which ignores ``setup.cfg``'s ``install_scripts``; for that case the small
  launcher scripts in ``scripts/`` are installed as data files into ``lib/kiro_hydraulic``.
  They are added only when a wheel is built, so the two ways never write the same file.

See docs/decisions/0001-packaging.md.
"""

import sys
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "kiro_hydraulic"

# executable name -> "module:function"; one list feeds console scripts and ros2-run launchers.
EXECUTABLES = {
    "kiro": "kiro_hydraulic.cli.main:main",
    "kiro_plant": "kiro_hydraulic.nodes.plant_node:main",
    "kiro_estimator": "kiro_hydraulic.nodes.estimator_node:main",
    "kiro_controller": "kiro_hydraulic.nodes.controller_node:main",
    "kiro_impedance": "kiro_hydraulic.nodes.impedance_node:main",
    "kiro_recorder": "kiro_hydraulic.nodes.recorder_node:main",
    "kiro_foxglove": "kiro_hydraulic.nodes.foxglove_node:main",
}

data_files = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
    (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
    (f"share/{PACKAGE}/config/matrix", glob("config/matrix/*.yaml")),
    (f"share/{PACKAGE}/config/foxglove", glob("config/foxglove/*.json")),
    (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
]
if any(cmd in sys.argv for cmd in ("bdist_wheel", "editable_wheel", "dist_info")):
    data_files.append((f"lib/{PACKAGE}", [f"scripts/{name}" for name in EXECUTABLES]))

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
