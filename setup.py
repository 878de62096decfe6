"""ament_python package hsv_ros: core and ROS glue (hsv_ros), nodes, orchestration and the `hsv` tool (hsv_sil)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'hsv_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['tests', 'tests.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/config/foxglove', glob('config/foxglove/*.json')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    # colcon test runs pytest only for a package that declares it (else unittest: "Ran 0 tests").
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='hsv_ros developers',
    maintainer_email='hsv_ros@example.com',
    description='SIL suite for the I&I adaptive controller of a hypersonic vehicle',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            # hsv_sil.entry imports each program's module only when started (Ctrl-C stays quiet).
            'hsv = hsv_sil.entry:hsv',
            'hsv_plant_node = hsv_sil.entry:plant_node',
            'hsv_reference_node = hsv_sil.entry:reference_node',
            'hsv_controller_node = hsv_sil.entry:controller_node',
            'hsv_navigation_node = hsv_sil.entry:navigation_node',
            'hsv_recorder_node = hsv_sil.entry:recorder_node',
            'hsv_foxglove_bridge = hsv_sil.entry:foxglove_bridge',
        ],
        # The testing API (docs/testing.md): its fixtures in every pytest session; `-p no:hsv_ros` turns it off.
        'pytest11': ['hsv_ros = hsv_sil.testing'],
    },
)
