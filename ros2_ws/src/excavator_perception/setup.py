from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_perception'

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
    description='Dump truck pose and dump goal from planar lasers and stereo.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'estimator_node = excavator_perception.estimator_node:main',
            'terrain_node = excavator_perception.terrain_node:main',
        ],
    },
)
