from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_sim'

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
    description='MuJoCo bridge: physics, granular payload, planar lasers and stereo camera.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = excavator_sim.sim_node:main',
            'stereo_node = excavator_sim.stereo_node:main',
            'topic_monitor = excavator_sim.topic_monitor:main',
            'render_gif = excavator_sim.render:main',
            'set_obstacles = excavator_sim.set_obstacles:main',
            'record_demo = excavator_bags.recorder:main',
            'play_bag = excavator_bags.player:main',
            'bag_info = excavator_bags.bagio:main',
        ],
    },
)
