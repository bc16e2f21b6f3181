from setuptools import find_packages, setup

PACKAGE = 'quad_sim'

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
    description=('Nonlinear 6-DOF variable-mass quadrotor plant node, scenarios, orchestrator, '
                 'MCAP recording, replay, reports and gain tuning.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'quad_sim_node = quad_sim.nodes.sim_node:main',
            'scenario_player = quad_sim.nodes.player:main',
            'run_scenario = quad_sim.run_scenario:main',
            'bag_info = quad_sim.bag.info:main',
            'bag_report = quad_sim.analysis.report:main',
            'bag_record = quad_sim.nodes.recorder:main',
            'node_container = quad_sim.nodes.container:main',
            'bag_replay = quad_sim.nodes.replay:main',
            'tune_gains = quad_sim.tuning.cli:main',
            'quad_cmd = quad_sim.command:main',
            'run_campaign = quad_sim.campaign.cli:main',
            'make_paper = quad_sim.paper_cli:main',
        ],
    },
)
