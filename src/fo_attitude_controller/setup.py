from setuptools import find_packages, setup

PACKAGE = 'fo_attitude_controller'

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
    description=('Cascade fractional-order PI (angle) / PD (rate) attitude control with a classic'
                 ' cascade PID baseline.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'attitude_controller_node = fo_attitude_controller.node:main',
        ],
    },
)
