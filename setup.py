"""ament_python package definition; also installs with pip into a venv of the PyPI ROS 2 wheels."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'zmp_mm_control'

NODES = ['plant', 'controller', 'zmp_observer', 'trajectory_generator', 'recorder', 'player',
         'viewer']

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/foxglove', glob('config/foxglove/*.json')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='zmp_mm_control developers',
    maintainer_email='zmp-mm-control@example.org',
    description='Whole-body operational-space control of a mobile manipulator with on-line '
                'tip-over avoidance by a ZMP disturbance observer (ROBIO 2018).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            f'{name} = {package_name}.nodes.{name}:main' for name in NODES
        ],
    },
)
