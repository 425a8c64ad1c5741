"""The graph's DDS transport choice (tier 1), and the loopback profile it installs."""

import os
import xml.etree.ElementTree as ET

import pytest

from slungload_ros.io.dds_transport import (LOOPBACK_PROFILE, apply_graph_dds_environment,
                                            graph_dds_environment)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')
NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_localhost_becomes_udp_on_the_loopback_without_shared_memory():
    out = graph_dds_environment({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, CONFIG)
    # rmw_fastrtps adds shared memory itself for LOCALHOST: the profile takes its place.
    assert out == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
                   'FASTRTPS_DEFAULT_PROFILES_FILE': os.path.join(CONFIG, LOOPBACK_PROFILE)}
    assert graph_dds_environment({'ROS_LOCALHOST_ONLY': '1'}, CONFIG) == out


@pytest.mark.parametrize('rng', ['', 'SUBNET', 'SYSTEM_DEFAULT'])
def test_a_wider_range_keeps_fast_dds_discovery_over_udp_only(rng):
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': rng} if rng else {}
    assert graph_dds_environment(env, CONFIG) == {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


@pytest.mark.parametrize('env', [
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'},
    {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
    {'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/lab.xml',
     'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
    {'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'},
])
def test_a_process_alone_another_rmw_or_the_users_own_choice_is_left_alone(env):
    assert graph_dds_environment(env, CONFIG) == {}


def test_apply_sets_the_variables_in_the_environment_it_is_given(monkeypatch):
    monkeypatch.setattr('slungload_ros.core.params.default_config_dir', lambda: CONFIG)
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    changes = apply_graph_dds_environment(env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert os.path.isfile(env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert changes['FASTRTPS_DEFAULT_PROFILES_FILE'] == env['FASTRTPS_DEFAULT_PROFILES_FILE']
    # A second process started from this one keeps the same choice.
    assert graph_dds_environment(env, CONFIG) == {}


def test_a_missing_profile_is_said_not_passed_over(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr('slungload_ros.core.params.default_config_dir', lambda: str(tmp_path))
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    assert apply_graph_dds_environment(env) == {}
    assert LOOPBACK_PROFILE in capsys.readouterr().err


def test_the_loopback_profile_is_udp_on_127_0_0_1_only_and_installed():
    root = ET.parse(os.path.join(CONFIG, LOOPBACK_PROFILE)).getroot()
    part = root.find('f:participant', NS)
    assert part.get('is_default_profile') == 'true'
    rtps = part.find('f:rtps', NS)
    assert rtps.find('f:useBuiltinTransports', NS).text == 'false'
    ids = [t.text for t in rtps.findall('f:userTransports/f:transport_id', NS)]
    descs = {d.find('f:transport_id', NS).text: d
             for d in root.findall('f:transport_descriptors/f:transport_descriptor', NS)}
    assert [descs[i].find('f:type', NS).text for i in ids] == ['UDPv4']
    assert [a.text for a in descs[ids[0]].findall('f:interfaceWhiteList/f:address', NS)] == \
        ['127.0.0.1']
    peers = [a.text for a in rtps.findall('f:builtin/f:initialPeersList//f:address', NS)]
    assert peers == ['127.0.0.1']
    assert "glob('config/*.xml')" in open(os.path.join(ROOT, 'setup.py')).read()
