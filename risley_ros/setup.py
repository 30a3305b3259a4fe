from glob import glob

from setuptools import find_packages, setup

package_name = "risley_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", ["../config/fastdds_free_buffers.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="risley developers",
    maintainer_email="risley@example.org",
    description="ROS glue, launch files and the launch/record subcommands of risley.",
    license="Apache-2.0",
    entry_points={
        "risley.commands": [
            "launch = risley_ros.launcher:register",
            "record = risley_ros.recorder:register",
            "experiment = risley_ros.experiment:register",
            "calibrate = risley_ros.calibrate:register",
        ],
    },
)
