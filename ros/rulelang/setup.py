"""The ament_python face of the project for colcon: the Python packages of the repository root
(as pyproject.toml declares them, read from there, not repeated), installed the ROS way:
executables in lib/rulelang/, package.xml, the ament index marker and the launch files in
share/. `pip install .` at the root stays the way to install without colcon."""

import os
import tomllib
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
project = pyproject["project"]
tool = pyproject["tool"]["setuptools"]
os.chdir(HERE)  # colcon runs setup.py from here; relative paths below are from here

setup(
    name="rulelang",
    version=project["version"],
    description=project["description"],
    license="Apache-2.0",
    packages=find_packages(where=os.path.relpath(ROOT), include=tool["packages"]["find"]["include"]),
    package_dir={"": os.path.relpath(ROOT)},
    package_data=tool["package-data"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/rulelang"]),
        ("share/rulelang", ["package.xml"]),
        ("share/rulelang/launch", sorted(glob("launch/*.launch.py"))),
    ],
    # The Python dependencies come from pip in the underlay (docs/ros2.md): colcon does not
    # install them, and a system ROS 2 has most of them as python3-* packages.
    install_requires=[],
    zip_safe=False,
    entry_points={"console_scripts": [f"{name} = {target}"
                                      for name, target in project["scripts"].items()]},
)
