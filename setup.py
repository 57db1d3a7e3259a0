"""ament_python package definition for deepc_avoidance."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'deepc_avoidance'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        (os.path.join('share', package_name, 'config', 'scenarios'),
         glob('config/scenarios/*.yaml')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='deepc_avoidance developers',
    maintainer_email='deepc-avoidance@example.com',
    description='Reactive obstacle avoidance for AUVs: geometric gradient lines (DeepC, 2005).',
    license='Apache-2.0',
    # tests_require alone is ignored by current setuptools (colcon would run 0 tests).
    tests_require=['pytest'],
    extras_require={'test': ['pytest', 'hypothesis']},
    entry_points={
        'console_scripts': [
            'guidance_node = deepc_avoidance.ros.guidance_node:main',
            'sim_vehicle = deepc_avoidance.ros.sim_vehicle_node:main',
            'closed_loop = deepc_avoidance.cli.closed_loop:main',
            'replay = deepc_avoidance.cli.replay:main',
            'benchmark = deepc_avoidance.cli.benchmark:main',
            'field = deepc_avoidance.cli.field:main',
            'sonar_obstacles = deepc_avoidance.ros.sonar_obstacles_node:main',
            'soak = deepc_avoidance.cli.soak:main',
            'node_load = deepc_avoidance.cli.node_load:main',
        ],
    },
)
