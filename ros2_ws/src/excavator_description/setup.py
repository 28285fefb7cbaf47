from glob import glob

from setuptools import find_packages, setup

package_name = 'excavator_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/mjcf',
         glob('mjcf/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Excavator autonomy maintainers',
    maintainer_email='maintainers@excavator-autonomy.org',
    description='The one MJCF model of the 20 t backhoe, its site, and the kinematics core.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
