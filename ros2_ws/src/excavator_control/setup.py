from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_control'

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
    description='Jacobian-inverse IK and PID joint control with feed-forward.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'control_node = excavator_control.control_node:main',
            'estop = excavator_control.estop:main',
            'scripted_operator = excavator_control.scripted_operator:main',
            'teleop = excavator_control.teleop:main',
        ],
    },
)
