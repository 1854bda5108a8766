from glob import glob

from setuptools import find_packages, setup

package_name = 'heli_studies'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    # The shipped studies and the HTML template of the study report, read next to the modules.
    package_data={package_name: ['studies/*.yaml', 'studies/gains/*.yaml', 'templates/*.j2']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/studies', sorted(glob('heli_studies/studies/*.yaml'))),
        ('share/' + package_name + '/studies/gains', sorted(glob('heli_studies/studies/gains/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='heli developers',
    maintainer_email='heli@example.com',
    description='Monte Carlo, sweep, comparison, tuning and sensitivity studies of the heli closed loop.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'heli_study = heli_studies.cli:main',
        ],
    },
)
