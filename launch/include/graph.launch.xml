<?xml version="1.0"?>
<!-- The semloc node graph, shared by robot.launch and replay.launch.
     Include it inside the robot's namespace. Not meant to be launched alone. -->
<launch>
  <arg name="robot" doc="the robot's namespace (no leading slash)"/>
  <arg name="driver" doc="camera source: openni2 or mcap"/>
  <arg name="device_id" default="#1" doc="OpenNI2 device (driver openni2)"/>
  <arg name="recording" default="" doc="MCAP file (driver mcap)"/>
  <arg name="rate" default="1.0" doc="replay speed (driver mcap)"/>
  <arg name="loop" default="false" doc="replay in a loop (driver mcap)"/>
  <arg name="map" doc="map file"/>
  <arg name="models" default="" doc="trained recognizers' directory (empty: the shipped models)"/>
  <arg name="detector" default="svm" doc="detector backend: svm, onnx or topic (docs/perception.md)"/>
  <arg name="model" default="" doc="the ONNX model (detector onnx)"/>
  <arg name="class_map" default="" doc="class map YAML or a shipped one by name (detector onnx: default coco)"/>
  <arg name="semantic" default="true" doc="fuse scene recognition in"/>
  <arg name="params" default="" doc="YAML file of model parameters (docs/model.md names) for localization_node"/>
  <arg name="respawn" default="false" doc="restart a node that dies (else a node that dies ends the launch)"/>
  <arg name="rviz" default="false" doc="start RViz with rviz/semloc.rviz (the map, the posterior, the pose)"/>
  <!-- a node that dies ends the launch when it is not respawned (required) -->
  <arg name="required" value="$(eval not respawn)"/>

  <group ns="camera">
    <node pkg="semloc" type="camera_node" name="camera_node" output="screen" respawn="$(arg respawn)"
          required="$(arg required)">
      <param name="driver" value="$(arg driver)"/>
      <param name="device_id" type="str" value="$(arg device_id)"/>
      <param name="recording" type="str" value="$(arg recording)"/>
      <param name="rate" value="$(arg rate)"/>
      <param name="loop" value="$(arg loop)"/>
      <remap from="odom" to="/$(arg robot)/odom"/>
      <remap from="ground_truth" to="/$(arg robot)/ground_truth"/>
    </node>
  </group>

  <node pkg="semloc" type="recognition_node" name="recognition_node" output="screen" respawn="$(arg respawn)"
          required="$(arg required)">
    <param name="map" type="str" value="$(arg map)"/>
    <param name="models" type="str" value="$(arg models)"/>
    <param name="detector" type="str" value="$(arg detector)"/>
    <param name="model" type="str" value="$(arg model)"/>
    <param name="class_map" type="str" value="$(arg class_map)"/>
  </node>

  <node pkg="semloc" type="localization_node" name="localization_node" output="screen" respawn="$(arg respawn)"
          required="$(arg required)">
    <param name="map" type="str" value="$(arg map)"/>
    <param name="models" type="str" value="$(arg models)"/>
    <param name="semantic" value="$(arg semantic)"/>
    <rosparam if="$(eval arg('params') != '')" command="load" file="$(arg params)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find semloc)/rviz/semloc.rviz"/>
</launch>
