"""station_demo: an ament_python package that depends on bellshadow_msgs."""
from setuptools import setup

setup(
    name="station_demo",
    version="0.1.0",
    packages=["station_demo"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/station_demo"]),
        ("share/station_demo", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="bellshadow maintainers",
    maintainer_email="maintainers@bellshadow.dev",
    description="A station team's package downstream of bellshadow_msgs.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["describe = station_demo.describe:main"]},
)
