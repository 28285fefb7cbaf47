from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_bringup'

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
    description='The autonomous truck load end to end: orchestration, metrics and evaluation.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'wait_ready = excavator_bringup.ready:main',
            'demo = excavator_bringup.demo:main',
            'evaluate = excavator_bringup.evaluate:main',
            'evaluate_obstacles = excavator_bringup.evaluate_obstacles:main',
            'evaluate_trucks = excavator_bringup.evaluate_trucks:main',
            'evaluate_ray = excavator_bringup.evaluate_ray:main',
            'fault_test = excavator_bringup.fault_test:main',
        ],
    },
)
