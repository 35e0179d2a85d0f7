"""
RobotModel: a URDF parsed once, for the node's limits, the chain and the collision geometry.

Limits are checked against the URDF's own ``<limit>`` attributes read with ElementTree; the
chain against one built from the file directly; parsing is counted at urdf_parser_py.
"""

import os
import xml.etree.ElementTree as ElementTree

import numpy as np
from numpy.testing import assert_array_equal
import pytest
from traj_node.cartesian import robot_model
from traj_node.cartesian.chain import KinematicChain
from traj_node.cartesian.robot_model import RobotModel
from traj_node.collision import RobotGeometry
from traj_node.core import InvalidInputError

URDF_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'urdf')
ARM6 = os.path.join(URDF_DIR, 'arm6.urdf')
ARM6_COLLISION = os.path.join(URDF_DIR, 'arm6_collision.urdf')

SMALL = """<robot name="small">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit effort="1" velocity="2.5"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
    <limit lower="-0.25" upper="0.75" effort="1" velocity="0"/>
  </joint>
  <joint name="free" type="revolute">
    <parent link="b"/><child link="c"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="mount" type="fixed"><parent link="c"/><child link="d"/></joint>
</robot>
"""


@pytest.fixture
def parses(monkeypatch):
    """Count the URDF parses of urdf_parser_py: a list that grows by one per parse."""
    from urdf_parser_py.urdf import URDF

    calls = []
    original = URDF.from_xml_string

    def counting(text):
        calls.append(1)
        return original(text)

    monkeypatch.setattr(URDF, 'from_xml_string', counting)
    return calls


def unique(text, tag):
    """Return ``text`` with a comment that makes it new to the model cache."""
    return text.replace('<robot ', f'<!-- {tag} {os.getpid()} {id(text)} -->\n<robot ', 1)


def test_one_parse_serves_the_limits_the_chain_and_the_collision_geometry(parses):
    """Check that a description asked for by every layer is parsed once."""
    with open(ARM6_COLLISION, encoding='utf-8') as stream:
        text = unique(stream.read(), 'once')
    model = RobotModel.from_urdf(text)
    assert RobotModel.from_urdf(text) is model
    assert RobotModel.from_urdf(model) is model
    names = model.movable_joint_names
    model.joint_limits(names)
    KinematicChain.from_urdf(text, 'base_link', 'tool0')
    RobotGeometry.from_urdf(text, 'base_link', names)
    assert len(parses) == 1


def test_the_cache_keeps_the_last_models_and_parses_an_older_one_again(parses):
    """Check that the cache holds CACHED_MODELS models, dropping the least recently used."""
    texts = [unique(SMALL, f'cache {k}') for k in range(robot_model.CACHED_MODELS + 1)]
    first = RobotModel.from_urdf(texts[0])
    for text in texts[1:robot_model.CACHED_MODELS]:
        RobotModel.from_urdf(text)
    assert RobotModel.from_urdf(texts[0]) is first  # used again: now the most recent
    assert len(parses) == robot_model.CACHED_MODELS
    RobotModel.from_urdf(texts[-1])  # one too many: texts[1] goes
    assert RobotModel.from_urdf(texts[0]) is first
    assert len(parses) == robot_model.CACHED_MODELS + 1
    RobotModel.from_urdf(texts[1])
    assert len(parses) == robot_model.CACHED_MODELS + 2


def test_joint_limits_are_the_urdfs_limit_attributes():
    """Check the velocity and position limits against the file's <limit> elements."""
    model = RobotModel.from_urdf(ARM6)
    names = model.movable_joint_names
    limits = {joint.get('name'): joint.find('limit')
              for joint in ElementTree.parse(ARM6).getroot().iter('joint')
              if joint.get('type') != 'fixed'}
    assert names == list(limits)
    velocity, positions = model.joint_limits(names[::-1])
    assert_array_equal(velocity, [float(limits[n].get('velocity')) for n in names[::-1]])
    assert_array_equal(positions, [[float(limits[n].get('lower')), float(limits[n].get('upper'))]
                                   for n in names[::-1]])


def test_continuous_unbounded_and_zero_velocity_joints():
    """Check that continuous or unbounded joints get +-inf, and no or zero velocity NaN."""
    model = RobotModel.from_urdf(SMALL)
    assert model.name == 'small'
    assert model.movable_joint_names == ['spin', 'slide', 'free']
    velocity, positions = model.joint_limits(['spin', 'slide', 'free'])
    assert velocity[0] == 2.5 and np.isnan(velocity[1:]).all()
    assert_array_equal(positions, [[-np.inf, np.inf], [-0.25, 0.75], [-np.inf, np.inf]])


def test_an_unknown_joint_is_named_with_its_index_and_the_known_ones():
    """Check the error for a joint that is not in the URDF."""
    with pytest.raises(InvalidInputError, match=r"^joint_names\[1\] 'elbow' is not a joint of "
                       r'robot_description \(known: free, mount, slide, spin\)$'):
        RobotModel.from_urdf(SMALL).joint_limits(['spin', 'elbow'])


def test_the_models_chain_is_the_files_chain():
    """Check that model.chain gives the chain of the same links, to the last bit."""
    chain = RobotModel.from_urdf(ARM6).chain('base_link', 'tool0')
    direct = KinematicChain.from_urdf(ARM6, 'base_link', 'tool0')
    assert chain.joint_names == direct.joint_names
    for q in np.random.default_rng(5).uniform(-3, 3, (20, 6)):
        assert_array_equal(chain.forward(q), direct.forward(q))


@pytest.mark.parametrize('urdf, field, message', [
    ('no/such/file.urdf', 'robot.urdf',
     r"^robot\.urdf is 'no/such/file\.urdf': neither URDF XML text nor an existing file$"),
    ('<robot name="x"><link name="a"/>', 'robot_description', r'^robot_description cannot be '
     'parsed: '),
])
def test_bad_descriptions_are_refused_naming_the_field(urdf, field, message):
    """Check that a missing file or malformed XML raises InvalidInputError naming the field."""
    with pytest.raises(InvalidInputError, match=message):
        RobotModel.from_urdf(urdf, field)


def test_a_file_that_is_not_utf8_is_refused_naming_the_field_and_the_file(tmp_path):
    binary = tmp_path / 'robot.urdf'
    binary.write_bytes(b'<robot name="x">\xff\xfe</robot>')
    with pytest.raises(InvalidInputError) as error:
        RobotModel.from_urdf(str(binary), 'robot.urdf')
    assert str(error.value) == (f"robot.urdf is '{binary}': the file is not UTF-8 text "
                                '(byte 16: invalid start byte)')
