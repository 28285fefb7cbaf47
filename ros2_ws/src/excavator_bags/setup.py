from setuptools import find_packages, setup

package_name = 'excavator_bags'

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
    description='rosbag2 I/O: MCAP/sqlite3 reading with recovery, MCAP writing, record and play.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'record_demo = excavator_bags.recorder:main',
            'play_bag = excavator_bags.player:main',
            'bag_info = excavator_bags.bagio:main',
            'bag_repair = excavator_bags.bagio:repair_main',
        ],
    },
)
