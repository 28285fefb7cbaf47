from setuptools import find_packages, setup

package_name = 'excavator_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Excavator autonomy maintainers',
    maintainer_email='maintainers@excavator-autonomy.org',
    description='Helpers for every node: parameters with units, QoS by role, time, main loop.',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
