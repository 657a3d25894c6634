<?xml version="1.0"?>
<!-- semloc on the robot: the Xtion (OpenNI2), recognition, localization and,
     with bridge:=true, the Zenoh bridge. Every node and topic lives in the
     robot's namespace (/$(arg robot)/...).
       roslaunch semloc robot.launch
       roslaunch semloc robot.launch robot:=mobe2 map:=/etc/semloc/map.yaml device_id:=#1 bridge:=true -->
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
  <arg name="rviz" default="false" doc="start RViz on the map, the posterior and the pose (rviz/semloc.rviz)"/>
  <arg name="bridge" default="false" doc="start the Zenoh bridge (semloc.bridge)"/>
  <arg name="bridge_config" default="$(find semloc)/firmware_config/zenoh/robot.json5"
       doc="Zenoh configuration of the bridge (default: listen on tcp/0.0.0.0:7447; robot-secure.json5 for TLS and users)"/>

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
    </include>

    <node if="$(arg bridge)" pkg="semloc" type="zenoh_bridge" name="zenoh_bridge" output="screen" respawn="true">
      <param name="robot" type="str" value="$(arg robot)"/>
      <param name="config" type="str" value="$(arg bridge_config)"/>
      <param name="map" type="str" value="$(arg map)"/>
      <param name="base_profile" type="str" value="$(find semloc)/firmware_config/robot/mobe.yaml"/>
    </node>
  </group>
</launch>
