"""ros2 launch adaptive_sph adaptive_sph.launch.py [scene:=...] [namespace:=...] [rviz:=true]"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("adaptive_sph")
    params = os.path.join(share, "config", "adaptive_sph.yaml")
    rviz_config = os.path.join(share, "config", "adaptive_sph.rviz")
    return LaunchDescription([
        DeclareLaunchArgument("scene", default_value="default", description="built-in scene or YAML file"),
        DeclareLaunchArgument("namespace", default_value="", description="node namespace"),
        DeclareLaunchArgument("params_file", default_value=params, description="parameters file"),
        DeclareLaunchArgument("rviz", default_value="true", description="start RViz with the cloud and wrenches"),
        Node(
            package="adaptive_sph",
            executable="adaptive_sph_node",
            name="adaptive_sph",
            namespace=LaunchConfiguration("namespace"),
            output="screen",
            emulate_tty=True,
            parameters=[LaunchConfiguration("params_file"), {"scene": LaunchConfiguration("scene")}],
        ),
        Node(
            package="rviz2",
            executable="rviz2",
            arguments=["-d", rviz_config],
            condition=IfCondition(LaunchConfiguration("rviz")),
            output="screen",
        ),
    ])
