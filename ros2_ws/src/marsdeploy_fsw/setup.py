from setuptools import find_packages, setup

package_name = "marsdeploy_fsw"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    package_data={package_name: ["*.xml"]},
    include_package_data=True,
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="marsdeploy",
    maintainer_email="marsdeploy@example.org",
    description="Client for external flight software under mars-deploy fsil --sequencer-cmd",
    license="Apache-2.0",
)
