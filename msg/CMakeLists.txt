cmake_minimum_required(VERSION 3.8)
project(muppet3d_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Keypoint2D.msg"
  "msg/Detection2D.msg"
  "msg/Detection2DArray.msg"
  "msg/AnimalPose3D.msg"
  "msg/AnimalPose3DArray.msg"
  "msg/IdentityBinding.msg"
  "msg/IdentityTable.msg"
  "msg/CameraCalibration.msg"
  "msg/RigCalibration.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
