"""The SIL node suite for a full ROS 2 install, as ``hsv sil --engine processes`` runs it.

    ros2 launch hsv_ros sil.launch.py uncertainty_case:=minus40 duration:=20.0 record:=true output:=run.mcap

The plant owns simulation time and ends the run; its exit shuts the launch down.
With ``record:=true`` the plant also waits for the recorder (by node name), so the
recording starts with the first state.
"""
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    params_file = LaunchConfiguration('params_file')
    record = LaunchConfiguration('record')
    plant = Node(
        package='hsv_ros', executable='hsv_plant_node', name='hsv_plant_node', output='screen',
        arguments=['--state-subscribers', PythonExpression(["'3' if '", record, "'.lower() == 'true' else '2'"]),
                   # by name: another subscriber cannot stand in for the recorder (without one: a peer anyway)
                   '--wait-for', PythonExpression(["'hsv_recorder_node' if '", record,
                                                   "'.lower() == 'true' else 'hsv_reference_node'"])],
        parameters=[params_file, {
            'uncertainty_case': LaunchConfiguration('uncertainty_case'),
            'duration': ParameterValue(LaunchConfiguration('duration'), value_type=float),
        }])
    return LaunchDescription([
        DeclareLaunchArgument('params_file', description='ROS 2 parameter file of the suite',
                              default_value=PathJoinSubstitution([FindPackageShare('hsv_ros'), 'config',
                                                                  'hsv_params.yaml'])),
        DeclareLaunchArgument('uncertainty_case', default_value='nominal',
                              description='aerodynamic uncertainty case (nominal, plus40, minus40, ...)'),
        DeclareLaunchArgument('duration', default_value='200.0', description='simulated run length (s)'),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record the topics to MCAP with hsv_recorder_node'),
        DeclareLaunchArgument('output', default_value='hsv_sil.mcap', description='MCAP file when record:=true'),
        plant,
        # Reference and controller take their time from the stamps of their inputs: no /clock needed.
        Node(package='hsv_ros', executable='hsv_reference_node', name='hsv_reference_node', output='screen',
             parameters=[params_file]),
        Node(package='hsv_ros', executable='hsv_controller_node', name='hsv_controller_node', output='screen',
             parameters=[params_file]),
        Node(package='hsv_ros', executable='hsv_recorder_node', name='hsv_recorder_node', output='screen',
             condition=IfCondition(record),
             parameters=[{'output': LaunchConfiguration('output'), 'use_sim_time': True}]),
        RegisterEventHandler(OnProcessExit(target_action=plant,
                                           on_exit=[EmitEvent(event=Shutdown(reason='the plant ended the run'))])),
    ])
