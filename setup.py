"""The pip/venv route of muppet3d_ros (colcon builds the package with CMakeLists.txt).

The console scripts are defined in setup.cfg, which CMakeLists.txt reads too.
"""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "muppet3d_ros"


def tree(src: str) -> list[tuple[str, list[str]]]:
    """data_files entries installing every file below ``src`` under share/PACKAGE/src."""
    entries: dict[str, list[str]] = {}
    for path in glob(f"{src}/**/*", recursive=True):
        if os.path.isfile(path):
            entries.setdefault(f"share/{PACKAGE}/{os.path.dirname(path)}", []).append(path)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["models/weights/*.pt", "skeletons/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *tree("config"),
        *tree("launch"),
        *tree("bags"),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="muppet3d_ros maintainers",
    maintainer_email="muppet3d@example.org",
    description="Online multi-camera 3D pose and identity tracking of animal groups for ROS 2.",
    license="MIT",
    python_requires=">=3.11",
)
