"""Launch the rulelang dispatcher (ROS 2 launch_ros).

    ros2 launch rulelang dispatcher.launch.py namespace:=car1 nets:=/path/to/bundle

`managed:=true` starts it as a lifecycle node (it then waits for `configure` and `activate`
from a lifecycle manager or `ros2 lifecycle set`); the default is the plain node that
configures and activates itself. Every `-p` parameter of the node can be given the same way.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = "rulelang"
EXECUTABLE = "rulelang-dispatcher"
NODE_NAME = "rulelang_dispatcher"
# name -> (default, type, description): the node's parameters (dispatcher/ros/params.py; a
# test keeps them equal). `start` is a string array: give it in a parameter file, e.g.
# `ros2 run rulelang rulelang-dispatcher --ros-args -p start:=[start]`.
ARGUMENTS = {
    "nets": ("generated_nets", "str", "bundle to run: deploy target, bundle or compiled folder"),
    "log": ("", "str", "folder of the MCAP log; empty: rulelang_logs/<time>-<pid>; none: none"),
    "params": ("", "str", "parameter-overrides YAML"),
    "safe_command": ("emergency_stop", "str", "command sent on deactivation and shutdown"),
    "snapshot_period": ("5.0", "float", "seconds between periodic snapshots"),
    "diagnostics_period": ("1.0", "float", "seconds between /diagnostics messages"),
    "heartbeat_period": ("0.1", "float", "seconds between heartbeats on rulelang/heartbeat"),
    "trusted_keys": ("", "str", "public key files whose signature a bundle must carry"),
    "bundle_root": ("", "str", "the folder bundles may be loaded from; empty: nets"),
    "policy": ("", "str", "YAML: which key may run, kill or reload what"),
    "insecure_dev_mode": ("false", "bool", "unsigned bundles and requests; never on a car"),
    "use_sim_time": ("false", "bool", "follow /clock"),
}
TYPES = {"str": str, "float": float, "bool": bool}


def generate_launch_description() -> LaunchDescription:
    args = [DeclareLaunchArgument("namespace", default_value="",
                                  description="namespace of the node and its car topics"),
            DeclareLaunchArgument("managed", default_value="false",
                                  description="start as a lifecycle (managed) node")]
    args += [DeclareLaunchArgument(name, default_value=default, description=text)
             for name, (default, _, text) in ARGUMENTS.items()]
    # Typed, so that an empty string stays a string (launch would read it as YAML).
    parameters = [{name: ParameterValue(LaunchConfiguration(name), value_type=TYPES[type_])
                   for name, (_, type_, _) in ARGUMENTS.items()}]
    common = {"package": PACKAGE, "executable": EXECUTABLE, "name": NODE_NAME,
              "namespace": LaunchConfiguration("namespace"), "parameters": parameters,
              "output": "screen"}
    return LaunchDescription([
        *args,
        Node(**common, condition=UnlessCondition(LaunchConfiguration("managed"))),
        LifecycleNode(**common, arguments=["--managed"],
                      condition=IfCondition(LaunchConfiguration("managed"))),
    ])
