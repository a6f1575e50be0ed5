"""Launch the dispatcher and the simulated car playing a scenario (ROS 2 launch_ros).

    ros2 launch rulelang dispatcher_simcar.launch.py scenario:=scenarios/stop_intersection.yaml

The simulated car drives /clock (`--clock master`), so the dispatcher runs on sim time; both
share one namespace. The dispatcher's arguments are those of dispatcher.launch.py.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "rulelang"
SIMCAR = "rulelang-simcar"


def generate_launch_description() -> LaunchDescription:
    dispatcher = os.path.join(get_package_share_directory(PACKAGE), "launch",
                              "dispatcher.launch.py")
    return LaunchDescription([
        DeclareLaunchArgument("scenario", description="scenario YAML the simulated car plays"),
        DeclareLaunchArgument("nets", default_value="generated_nets"),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument("rate", default_value="1.0",
                              description="simulated time per second of wall time"),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(dispatcher),
            launch_arguments={"nets": LaunchConfiguration("nets"),
                              "namespace": LaunchConfiguration("namespace"),
                              "use_sim_time": "true"}.items()),
        Node(package=PACKAGE, executable=SIMCAR, name="rulelang_simcar",
             namespace=LaunchConfiguration("namespace"), output="screen",
             arguments=[LaunchConfiguration("scenario"), "--nets", LaunchConfiguration("nets"),
                        "--rate", LaunchConfiguration("rate")]),
    ])
