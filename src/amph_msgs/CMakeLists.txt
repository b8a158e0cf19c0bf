cmake_minimum_required(VERSION 3.8)
project(amph_msgs)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/EmgSamples.msg"
  "msg/Gesture.msg"
  "msg/GraspPrediction.msg"
  "msg/Understanding.msg"
  "msg/HandCommand.msg"
  "msg/GraspLabel.msg"
  "msg/GraspExample.msg"
  "msg/HandStatus.msg"
  "msg/GraspModel.msg"
  "srv/Retrain.srv"
  "srv/PlaceObject.srv"
  "srv/Calibrate.srv"
  DEPENDENCIES std_msgs sensor_msgs
)

# amph_common: the project's shared vocabulary (grasp, action and gesture names) and test
# helpers, in plain Python with no rclpy import, so every package's core can use them.
ament_python_install_package(amph_common)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
