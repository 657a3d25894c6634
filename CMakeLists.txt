cmake_minimum_required(VERSION 3.0.2)
project(semloc)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  sensor_msgs
  geometry_msgs
  nav_msgs
  std_srvs
  dynamic_reconfigure
)

# The Python package lives in src/semloc (see setup.py).
catkin_python_setup()

# Messages and services (msg/, srv/) are added by the ROS issue.
file(GLOB SEMLOC_MSGS RELATIVE ${PROJECT_SOURCE_DIR}/msg ${PROJECT_SOURCE_DIR}/msg/*.msg)
file(GLOB SEMLOC_SRVS RELATIVE ${PROJECT_SOURCE_DIR}/srv ${PROJECT_SOURCE_DIR}/srv/*.srv)
if(SEMLOC_MSGS)
  add_message_files(FILES ${SEMLOC_MSGS})
endif()
if(SEMLOC_SRVS)
  add_service_files(FILES ${SEMLOC_SRVS})
endif()
if(SEMLOC_MSGS OR SEMLOC_SRVS)
  generate_messages(DEPENDENCIES std_msgs sensor_msgs geometry_msgs nav_msgs)
endif()

# dynamic_reconfigure: cfg/*.cfg generate their rows from semloc's parameter
# table (semloc.ros.dynparams), running in the project's venv.
generate_dynamic_reconfigure_options(cfg/ModelParams.cfg cfg/PipelineSettings.cfg)

catkin_package(CATKIN_DEPENDS message_runtime std_msgs sensor_msgs geometry_msgs nav_msgs std_srvs
               dynamic_reconfigure)

# ROS node executables (thin wrappers over semloc.ros) live in nodes/.
file(GLOB SEMLOC_NODES ${PROJECT_SOURCE_DIR}/nodes/*)
if(SEMLOC_NODES)
  catkin_install_python(PROGRAMS ${SEMLOC_NODES} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()

install(DIRECTORY launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
# firmware_config/robot/mobe.yaml links to the package data: install the file, not the link
install(DIRECTORY firmware_config DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION} PATTERN "mobe.yaml" EXCLUDE)
install(FILES src/semloc/data/robot/mobe.yaml DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/firmware_config/robot)
install(DIRECTORY src/semloc/data/worlds DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

# The nodes of an install space run with the interpreter that has semloc's
# Python dependencies: by default the source tree's venv (make venv);
# -DSEMLOC_PYTHON=/path/to/python to choose another (semloc.ros._bootstrap).
set(SEMLOC_PYTHON "${PROJECT_SOURCE_DIR}/.venv/bin/python" CACHE STRING "interpreter of the installed nodes")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/semloc_python "${SEMLOC_PYTHON}\n")
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/semloc_python DESTINATION ${CATKIN_PACKAGE_PYTHON_DESTINATION}/ros)
