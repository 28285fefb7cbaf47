from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_foxglove'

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
    description='The graph live in Foxglove: every topic over the Foxglove WebSocket protocol, '
                'as CDR with ros2msg schemas.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'foxglove_bridge = excavator_foxglove.bridge_node:main',
        ],
    },
)
