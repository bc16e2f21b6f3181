from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'quad_common'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        # The project's config/ (vehicle, schedule, parameter files, scenarios),
        # installed so that nodes started outside the checkout find it.
        ('share/' + PACKAGE + '/config', glob('../../config/*.yaml')),
        ('share/' + PACKAGE + '/config/scenarios', glob('../../config/scenarios/*.yaml')),
        ('share/' + PACKAGE + '/config/conditions', glob('../../config/conditions/*.yaml')),
        ('share/' + PACKAGE + '/config/campaigns', glob('../../config/campaigns/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad maintainers',
    maintainer_email='maintainers@users.noreply.github.com',
    description=('Shared glue of the quadrotor stack: topic names, QoS, message <-> numpy '
                 'conversions, the lockstep tick helper, configuration loading.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
        ],
    },
)
