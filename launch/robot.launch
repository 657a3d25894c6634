<?xml version="1.0"?>
<!-- semloc on the robot: the Xtion (OpenNI2), recognition, localization and,
     with bridge:=true, the Zenoh bridge. Every node and topic lives in the
     robot's namespace (/$(arg robot)/...).
       roslaunch semloc robot.launch
       roslaunch semloc robot.launch robot:=mobe2 map:=/etc/semloc/map.yaml device_id:=#1 bridge:=true
       roslaunch semloc robot.launch bridge:=true record:=tour    # a tour for map building: ./tour_<date>.bag
     record:= runs rosbag record on the camera, odometry, cmd_vel and /semloc/room_mark (the room marks
     of docs/mapping.md), which is what `semloc map build` reads. -->
<launch>
  <arg name="robot" default="mobe" doc="the robot's name, used as the namespace of every node and topic"/>
  <arg name="map" default="$(find semloc)/worlds/uc3m.yaml" doc="map file (YAML)"/>
  <arg name="models" default="" doc="trained recognizers' directory (empty: the models shipped with semloc)"/>
  <arg name="detector" default="svm" doc="detector backend: svm, onnx (with model, class_map) or topic (docs/perception.md)"/>
  <arg name="model" default="" doc="the ONNX model file (detector onnx)"/>
  <arg name="class_map" default="" doc="class map YAML or a shipped one by name (detector onnx; default coco)"/>
  <arg name="device_id" default="#1" doc="OpenNI2 device: #1 (first), a URI or a serial number"/>
  <arg name="semantic" default="true" doc="fuse scene recognition in (false: plain HMM)"/>
  <arg name="params" default="" doc="YAML file of model parameters (docs/model.md names) for localization_node"/>
  <arg name="camera_respawn_delay" default="5" doc="seconds between two starts of the camera node while no camera is there"/>
  <arg name="rviz" default="false" doc="start RViz on the map, the posterior and the pose (rviz/semloc.rviz)"/>
  <arg name="bridge" default="false" doc="start the Zenoh bridge (semloc.bridge)"/>
  <arg name="bridge_config" default="$(find semloc)/firmware_config/zenoh/robot.json5"
       doc="Zenoh configuration of the bridge (default: listen on tcp/0.0.0.0:7447; robot-secure.json5 for TLS and users)"/>

  <arg name="record" default="" doc="record a tour with rosbag: the bag's path prefix (rosbag record -o; a relative one is taken from the directory roslaunch runs in); empty: no recording"/>
  <arg name="_record" value="$(eval arg('record') if arg('record').startswith('/') else env('PWD') + '/' + arg('record'))"/>

  <group ns="$(arg robot)">
    <include file="$(find semloc)/launch/include/graph.launch.xml">
      <arg name="robot" value="$(arg robot)"/>
      <arg name="driver" value="openni2"/>
      <arg name="device_id" value="$(arg device_id)"/>
      <arg name="map" value="$(arg map)"/>
      <arg name="models" value="$(arg models)"/>
      <arg name="detector" value="$(arg detector)"/>
      <arg name="model" value="$(arg model)"/>
      <arg name="class_map" value="$(arg class_map)"/>
      <arg name="semantic" value="$(arg semantic)"/>
      <arg name="params" value="$(arg params)"/>
      <arg name="rviz" value="$(arg rviz)"/>
      <arg name="respawn" value="true"/>
      <arg name="respawn_delay" value="$(arg camera_respawn_delay)"/>
    </include>

    <node if="$(arg bridge)" pkg="semloc" type="zenoh_bridge" name="zenoh_bridge" output="screen" respawn="true">
      <param name="robot" type="str" value="$(arg robot)"/>
      <param name="config" type="str" value="$(arg bridge_config)"/>
      <param name="map" type="str" value="$(arg map)"/>
      <param name="base_profile" type="str" value="$(find semloc)/firmware_config/robot/mobe.yaml"/>
    </node>

    <!-- the tour: raw images (the camera node publishes raw), intrinsics, odometry, commands and room marks -->
    <node if="$(eval arg('record') != '')" pkg="rosbag" type="record" name="record_tour" output="screen"
          args="-o $(arg _record) camera/rgb/image_raw camera/depth/image_raw camera/rgb/camera_info odom cmd_vel
                /semloc/room_mark"/>
  </group>
</launch>
