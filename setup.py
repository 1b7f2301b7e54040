"""Build and install antislip_ros (ament_python: ``colcon build`` or ``pip install``)."""
import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "antislip_ros"
HERE = Path(__file__).resolve().parent
VERSION = re.search(
    r'^__version__ = "([^"]+)"', (HERE / PACKAGE / "__init__.py").read_text(), re.MULTILINE
).group(1)

EXECUTABLES = {
    "antislip": "antislip_ros.cli:main",
    "plant": "antislip_ros.nodes.start:plant",
    "track_tribology": "antislip_ros.nodes.start:track_tribology",
    "axle_controller": "antislip_ros.nodes.start:axle_controller",
    "distributor_valve": "antislip_ros.nodes.start:distributor_valve",
    "mcap_recorder": "antislip_ros.nodes.start:mcap_recorder",
    "can_bridge": "antislip_ros.nodes.start:can_bridge",
    "can_unit": "antislip_ros.can.unit:main",
}

setup(
    name=PACKAGE,
    version=VERSION,
    description="Hardware-in-the-loop simulation of railway wheel-slide protection on ROS 2",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*", "msg_defs", "msg_defs.*"]),
    package_data={"msg_defs": ["*.yaml"],
                  PACKAGE: ["fastdds_profile.xml", "scenarios/*.yaml", "campaign/*.yaml",
                            "can/*.dbc", "programmes/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/foxglove", ["foxglove/antislip.json"]),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    ],
    # rclpy and the message packages come from the ROS 2 install or the ros-* wheels.
    # setproctitle: each node that antislip run forks shows its own command line
    install_requires=["setuptools", "numpy", "numba>=0.60", "pyyaml", "mcap", "setproctitle"],
    extras_require={
        # can_bridge and can_unit only: the bus (python-can; pyserial for its slcan interface)
        # and the DBC's frames (cantools)
        "can": ["python-can>=4.0", "cantools>=39.0", "pyserial>=3.4"],
        # antislip campaign and optimise: Dask cluster, Parquet dataset, progress, CMA-ES,
        # the statistics of the paired comparisons, the global sensitivity (SALib)
        "campaign": ["dask[distributed]", "pyarrow", "pandas", "polars", "tqdm", "cma", "scipy",
                     "SALib"],
        # antislip rig: its junit.xml
        "rig": ["junitparser>=3"],
        # make docs: the Sphinx manual in doc/ (MyST Markdown, the argparse reference, the theme)
        "docs": ["sphinx>=7", "myst-parser>=2", "sphinx-argparse>=0.4", "furo"],
    },
    zip_safe=False,
    entry_points={
        "console_scripts": [f"{name} = {target}" for name, target in EXECUTABLES.items()],
    },
)
