"""``node_container`` (run_scenario --compose): its plan file, its arguments, its failures.

The composed run's flight itself is a system test (test/test_determinism.py:
the same bag as the multi-process run). Here: the plan round trip, that each
node gets the arguments its own process would, that a bad plan or a bad
parameter ends the container with exit 2 and a message naming it before any
node joins the graph.
"""

import json
import subprocess
from pathlib import Path

import pytest

from quad_common.config import load_vehicle
from quad_common.isolation import find_executable
from quad_sim.nodes import container
from quad_sim.orchestrator import plan_run
from quad_sim.scenario import load_scenario


def plans(tmp_path):
    scenario = load_scenario('constant_mass', load_vehicle())
    return plan_run(scenario, 'fo_ib', 'lockstep', 1.0, tmp_path / 'bag', 'lyapunov',
                    watched=False, params_path=tmp_path / 'params.yaml')


def test_a_plan_reads_back_as_written(tmp_path):
    written = plans(tmp_path)
    read = container.read_plan(container.write_plan(tmp_path / 'plan.json', written))
    assert [p['name'] for p in read] == [p.name for p in written]
    for plan, back in zip(written, read):
        assert back['executable'] == plan.executable
        assert back['params'] == json.loads(json.dumps(plan.params))
        assert back['args'] == list(plan.args)


def test_each_node_gets_the_arguments_of_its_own_process(tmp_path):
    by_name = {p.name: p for p in plans(tmp_path)}
    recorder = container.read_plan(container.write_plan(tmp_path / 'plan.json',
                                                        [by_name['bag_recorder'],
                                                         by_name['quad_sim']]))[0]
    own, cli_args = container.node_arguments(recorder)
    assert own[:2] == ['-o', str(tmp_path / 'bag')]
    assert cli_args[:1] == ['--ros-args'] and '-p' in cli_args
    assert 'mode:="lockstep"' in cli_args
    attitude = {'name': 'attitude_controller', 'executable': 'attitude_controller_node',
                'params': {'nominal_mass_kg': 25.0, 'mode': 'lockstep'},
                'args': ['--ros-args', '--params-file', 'set.yaml']}
    own, cli_args = container.node_arguments(attitude)
    assert own == []
    assert cli_args == ['--ros-args', '--params-file', 'set.yaml',
                        '-p', 'nominal_mass_kg:=25.0', '-p', 'mode:="lockstep"']




@pytest.mark.parametrize('text, problem', [
    ('{not json', 'cannot read the plan'),
    ('{"name": "quad_sim"}', 'a plan is a list'),
    ('[{"name": "x", "executable": "rm_rf", "params": {}, "args": []}]',
     "unknown executable 'rm_rf'"),
    ('[]', 'exactly one quad_sim_node'),
])
def test_a_bad_plan_is_refused_naming_the_file(tmp_path, capsys, text, problem):
    path = tmp_path / 'plan.json'
    path.write_text(text)
    with pytest.raises(container.PlanError, match=problem):
        container.read_plan(path)
    assert container.main([str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and problem in err


def test_a_bad_parameter_ends_the_container_before_the_graph(tmp_path, lease):
    by_name = {p.name: p for p in plans(tmp_path)}
    sim = by_name['quad_sim']
    bad = type(sim)(sim.name, sim.package, sim.executable,
                    {**sim.params, 'duration_s': -5.0}, sim.args)
    path = container.write_plan(tmp_path / 'plan.json', [bad])
    result = subprocess.run([str(find_executable('quad_sim', 'node_container')), str(path)],
                            env=lease.env(), capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'configuration error: quad_sim:' in result.stderr
    assert 'duration_s' in result.stderr


def test_run_scenario_refuses_compose_with_a_restart(tmp_path):
    result = subprocess.run([str(find_executable('quad_sim', 'run_scenario')),
                             'constant_mass', '--compose', '--restart-on-failure',
                             '--out', str(tmp_path)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2
    assert '--compose runs every node in one process' in result.stderr
    assert not Path(tmp_path, 'bag').exists()
