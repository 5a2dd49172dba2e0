cmake_minimum_required(VERSION 3.19)  # file(CHMOD)
project(muppet3d_ros)

# One ROS package: the interfaces in msg/ (muppet3d_ros/msg/...), the Python
# package muppet3d_ros/, its executables in lib/muppet3d_ros, config/, launch/
# and bags/ in share/muppet3d_ros. The venv route (scripts/setup_venv.sh)
# builds the interfaces only and installs the Python code with pip (setup.py).
option(MUPPET3D_INTERFACES_ONLY
  "Install only the generated interfaces (the Python code comes from pip -e)" OFF)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Keypoint2D.msg"
  "msg/Detection2D.msg"
  "msg/Detection2DArray.msg"
  "msg/AnimalPose3D.msg"
  "msg/AnimalPose3DArray.msg"
  "msg/IdentityBinding.msg"
  "msg/IdentityEvent.msg"
  "msg/IdentityTable.msg"
  "msg/PredictedPose3DArray.msg"
  "msg/CameraCalibration.msg"
  "msg/RigCalibration.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

if(NOT MUPPET3D_INTERFACES_ONLY)
  # rosidl_generate_interfaces() has already called
  # ament_python_install_package(muppet3d_ros) for the generated modules, and
  # a second call for the same name fails on Jazzy (ros2/rosidl_python#141),
  # so our modules are installed into the same package directory here; our
  # __init__.py is installed after, and replaces, rosidl's empty one.
  install(DIRECTORY ${PROJECT_NAME}/
    DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}"
    PATTERN "__pycache__" EXCLUDE
    PATTERN "*.pyc" EXCLUDE)

  # Console scripts, as setup.py's entry points (read from setup.cfg, their
  # one definition), in lib/<package> where `ros2 run` looks.
  get_executable_path(_python Python3::Interpreter CONFIGURE)
  file(STRINGS setup.cfg _entry_points
    REGEX "^[ \t]+[A-Za-z0-9_]+[ \t]*=[ \t]*${PROJECT_NAME}[A-Za-z0-9_.]*:[A-Za-z0-9_]+[ \t]*$")
  if(NOT _entry_points)
    message(FATAL_ERROR "no console_scripts found in setup.cfg")
  endif()
  foreach(_line IN LISTS _entry_points)
    string(REGEX MATCH "([A-Za-z0-9_]+)[ \t]*=[ \t]*([A-Za-z0-9_.]+):([A-Za-z0-9_]+)" _ "${_line}")
    set(_script "${CMAKE_CURRENT_BINARY_DIR}/scripts/${CMAKE_MATCH_1}")
    file(WRITE "${_script}" "#!${_python}\nimport sys\n\nfrom ${CMAKE_MATCH_2} import ${CMAKE_MATCH_3}\n\nif __name__ == \"__main__\":\n    sys.exit(${CMAKE_MATCH_3}())\n")
    # Executable in the build tree too: --symlink-install links to it.
    file(CHMOD "${_script}" PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE
      GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
    install(PROGRAMS "${_script}" DESTINATION lib/${PROJECT_NAME})
  endforeach()

  install(DIRECTORY config launch bags DESTINATION share/${PROJECT_NAME})
else()
  # The venv route: keep the generated modules (muppet3d_ros/msg, typesupport
  # extensions) and let pip own the muppet3d_ros distribution and the code.
  # rosidl's empty __init__.py is replaced by one that adds the source package
  # to __path__ (PathFinder finds this directory before pip's editable
  # finder). Written at install time: an install(FILES) of a file generated
  # in the same second as rosidl's is skipped as "Up-to-date".
  set(_site "\$ENV{DESTDIR}${CMAKE_INSTALL_PREFIX}/${PYTHON_INSTALL_DIR}")
  set(_src "${CMAKE_CURRENT_SOURCE_DIR}/${PROJECT_NAME}")
  install(CODE "
    file(WRITE \"${_site}/${PROJECT_NAME}/__init__.py\" \"# Written by CMakeLists.txt (MUPPET3D_INTERFACES_ONLY): the generated
# interfaces are here, the code is the editable source tree ${_src}.
__path__.append('${_src}')
exec(compile(open('${_src}/__init__.py').read(), '${_src}/__init__.py', 'exec'))
\")
    file(GLOB _eggs \"${_site}/${PROJECT_NAME}-*.egg-info\")
    if(_eggs)
      file(REMOVE_RECURSE \${_eggs})
    endif()")
endif()

if(BUILD_TESTING)
  # `colcon test` runs the ROS-free core's unit tests: no DDS, no node processes,
  # no data outside the repository, 2 minutes on two cores. The graph, node,
  # model and real-data tests run with `make test` (the whole suite, in the venv).
  # One ctest test per file, so colcon test-result names the file that failed; run
  # from the source tree, where they find config/ and test/data/.
  find_package(ament_cmake_pytest REQUIRED)
  set(_core_tests
    test_calibration test_calibration_camera test_calibration_formats test_frame_queue
    test_fusion_core test_head test_identity test_skeleton test_smoothing test_sort_core
    test_sort_validate test_sync test_triangulation test_triangulation_properties)
  foreach(_test IN LISTS _core_tests)
    ament_add_pytest_test(${_test} "test/${_test}.py"
      WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
      TIMEOUT 300)
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
