from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_task'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Excavator autonomy maintainers',
    maintainer_email='maintainers@excavator-autonomy.org',
    description='The truck load as a ROS 2 action: excavator/load_truck, pass by pass.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['load_truck = excavator_task.load_truck_node:main']},
)
