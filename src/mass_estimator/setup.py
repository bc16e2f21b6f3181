from setuptools import find_packages, setup

PACKAGE = 'mass_estimator'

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
    description=('Online mass estimation: the paper\'s Lyapunov adaptive law (Eq. 34) and a '
                 'hover-thrust Kalman filter.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'mass_estimator_node = mass_estimator.node:main',
        ],
    },
)
