from setuptools import find_packages, setup

PACKAGE = 'ib_position_controller'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad maintainers',
    maintainer_email='maintainers@users.noreply.github.com',
    description=('Integral backstepping position control with adaptive disturbance compensation '
                 'and a classic PID baseline.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'position_controller_node = ib_position_controller.node:main',
        ],
    },
)
