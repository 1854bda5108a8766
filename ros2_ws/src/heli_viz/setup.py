from glob import glob

from setuptools import find_packages, setup

package_name = 'heli_viz'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.json'))),
        ('share/' + package_name + '/config/parameters', sorted(glob('config/parameters/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='heli developers',
    maintainer_email='heli@example.com',
    description='Live visualisation of the heli stack: a Foxglove WebSocket server and its layout.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'heli_foxglove = heli_viz.foxglove_node:main',
            'heli_foxglove_bridge = heli_viz.subprotocol_bridge:main',
        ],
    },
)
