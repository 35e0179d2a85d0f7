from glob import glob

from setuptools import find_packages, setup

package_name = 'traj_node'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/msg_examples', glob('msg_examples/*.yaml')),
        ('share/' + package_name + '/examples', glob('examples/*.yaml')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'ruckig', 'toppra',
                      'urdf-parser-py', 'python-fcl', 'ompl', 'rosbags'],
    extras_require={'plot': ['matplotlib'], 'test': ['pytest'], 'meshes': ['trimesh']},
    zip_safe=True,
    maintainer='traj_node maintainers',
    maintainer_email='traj-node-maintainers@example.org',
    description='Waypoint goals to smooth, limit-respecting robot trajectories for ROS 2.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'traj_node = traj_node.ros.node:main',
            'traj_node_lifecycle = traj_node.ros.lifecycle_node:main',
            'traj-plan = traj_node.tools.cli:main',
            'traj-send = traj_node.ros.send:main',
            'traj-demo = traj_node.tools.demo:main',
            'traj-teach = traj_node.ros.teach_node:main',
            'traj-record = traj_node.tools.record:main',
            # The simulated robot alone (also `traj_node sim`): `ros2 run traj_node sim`.
            'sim = traj_node.ros.sim:main',
        ],
    },
)
