cmake_minimum_required(VERSION 3.0.2)
project(semloc)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  sensor_msgs
  geometry_msgs
  nav_msgs
  std_srvs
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

catkin_package(CATKIN_DEPENDS message_runtime std_msgs sensor_msgs geometry_msgs nav_msgs std_srvs)

# ROS node executables (thin wrappers over semloc.ros) live in nodes/.
file(GLOB SEMLOC_NODES ${PROJECT_SOURCE_DIR}/nodes/*)
if(SEMLOC_NODES)
  catkin_install_python(PROGRAMS ${SEMLOC_NODES} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()

install(DIRECTORY launch firmware_config DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
install(DIRECTORY src/semloc/data/worlds DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
