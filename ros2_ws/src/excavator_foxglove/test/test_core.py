"""The bridge's pure core: topic filter, schemas, watchers, latched cache (no middleware)."""
from excavator_bags.bagio import BagError, Types
from excavator_foxglove.core import check_patterns, is_heavy, LatchedCache, ros2msg_schema
from excavator_foxglove.core import TopicFilter, Watchers
import pytest


def test_the_filter_matches_whole_names_and_never_serves_the_graphs_own_topics():
    every = TopicFilter(['.*'])
    assert every.wants('/joint_states') and every.wants('/stereo/left/image_raw')
    assert not every.wants('/rosout') and not every.wants('/parameter_events')
    assert not every.wants('/mujoco_sim/_hidden') and not every.wants('/_x/y')
    some = TopicFilter(['/joint_states', '/scan/.*'])
    assert some.wants('/scan/upper') and some.wants('/joint_states')
    assert not some.wants('/joint_states_raw') and not some.wants('/clock')


def test_bad_patterns_are_refused_with_a_reason():
    assert check_patterns(['.*']) is None
    assert 'at least one pattern' in check_patterns([])
    assert 'at least one pattern' in check_patterns([''])
    assert 'not a regular expression' in check_patterns(['/scan/(upper'])
    with pytest.raises(ValueError):
        TopicFilter(['['])


def test_the_schema_is_the_one_bagio_writes_into_mcap():
    types = Types()
    name, text = ros2msg_schema(types, 'sensor_msgs/JointState')
    assert name == 'sensor_msgs/msg/JointState'
    assert text == types.msgdef(name)[0]  # the recorder's schema, character for character
    assert text.splitlines()[0] == 'std_msgs/Header header'
    assert 'MSG: std_msgs/Header' in text and 'MSG: builtin_interfaces/Time' in text
    assert 'float64[] position' in text
    # A type of this workspace, found from its .msg file.
    name, text = ros2msg_schema(types, 'excavator_interfaces/msg/PayloadStatus')
    assert name == 'excavator_interfaces/msg/PayloadStatus' and text
    with pytest.raises(BagError, match='unknown message type'):
        ros2msg_schema(types, 'no_such_pkg/msg/Nothing')


def test_heavy_types_are_images_and_clouds():
    assert is_heavy('sensor_msgs/msg/Image') and is_heavy('sensor_msgs/msg/PointCloud2')
    assert not is_heavy('sensor_msgs/msg/JointState')


def test_watchers_count_clients_per_topic():
    w = Watchers()
    assert w.add('/a', 1) is True
    assert w.add('/a', 2) is False
    assert w.watched() == {'/a'} and w.count('/a') == 2
    assert w.remove('/a', 1) is False
    assert w.remove('/a', 2) is True
    assert w.watched() == set() and w.count('/a') == 0
    assert w.remove('/never', 3) is True


def test_the_latched_cache_keeps_the_last_messages_of_latched_topics_only():
    c = LatchedCache()
    c.keep('/plain', 1, b'x')
    assert c.kept('/plain') == []
    c.latch('/robot_description', 2)
    for t in range(4):
        c.keep('/robot_description', t, bytes([t]))
    assert c.kept('/robot_description') == [(2, b'\x02'), (3, b'\x03')]
    c.forget('/robot_description')
    assert c.kept('/robot_description') == []
