import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'heli_runtime'


def share_tree(src_dir, pattern):
    """Return data_files entries installing src_dir/**/pattern into share/<package>/src_dir/.

    Subdirectories are kept. Globbed at build time: a new file needs no edit here, only a rebuild.
    """
    entries = []
    for dirpath, dirnames, _ in os.walk(src_dir):
        dirnames.sort()
        files = sorted(f for f in glob(os.path.join(dirpath, pattern)) if os.path.isfile(f))
        if files:
            entries.append((os.path.join('share', package_name, dirpath), files))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['fastdds_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + share_tree('config', '*.yaml'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='heli developers',
    maintainer_email='heli@example.com',
    description='Node runtime of the heli project: main loop, real-time settings, parameters, wire codec, signing.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            # ---- executables of heli_runtime: add 'name = heli_runtime.module:main' lines here ----
            # ---- end of executables ----
        ],
    },
)
