from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_dmp_planner'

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
    description='DMP library learned from demonstrations; plans truck loads through services.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'planner_node = excavator_dmp_planner.planner_node:main',
            'plan_load = excavator_dmp_planner.cli:plan_main',
            'learn = excavator_dmp_planner.cli:learn_main',
            'list_primitives = excavator_dmp_planner.cli:list_main',
        ],
    },
)
