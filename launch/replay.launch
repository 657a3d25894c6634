<?xml version="1.0"?>
<!-- The robot's graph on a recording (MCAPReplayDriver), anywhere:
       roslaunch semloc replay.launch recording:=rec.mcap
       roslaunch semloc replay.launch recording:=rec.mcap rate:=2 loop:=true -->
<launch>
  <arg name="recording" doc="the MCAP recording to replay (required)"/>
  <arg name="rate" default="1.0" doc="replay speed: 1 = real time, 2 = twice as fast, 0 = as fast as possible"/>
  <arg name="loop" default="false" doc="start the recording again when it ends"/>
  <arg name="robot" default="mobe" doc="namespace of every node and topic"/>
  <arg name="map" default="$(find semloc)/worlds/uc3m.yaml" doc="map file (YAML)"/>
  <arg name="models" default="" doc="trained recognizers' directory (empty: the models shipped with semloc)"/>
  <arg name="detector" default="svm" doc="detector backend: svm, onnx (with model, class_map) or topic (docs/perception.md)"/>
  <arg name="model" default="" doc="the ONNX model file (detector onnx)"/>
  <arg name="class_map" default="" doc="class map YAML or a shipped one by name (detector onnx; default coco)"/>
  <arg name="semantic" default="true" doc="fuse scene recognition in (false: plain HMM)"/>
  <arg name="params" default="" doc="YAML file of model parameters (docs/model.md names) for localization_node"/>
  <arg name="rviz" default="false" doc="start RViz on the map, the posterior and the pose (rviz/semloc.rviz)"/>

  <group ns="$(arg robot)">
    <include file="$(find semloc)/launch/include/graph.launch.xml">
      <arg name="robot" value="$(arg robot)"/>
      <arg name="driver" value="mcap"/>
      <arg name="recording" value="$(arg recording)"/>
      <arg name="rate" value="$(arg rate)"/>
      <arg name="loop" value="$(arg loop)"/>
      <arg name="map" value="$(arg map)"/>
      <arg name="models" value="$(arg models)"/>
      <arg name="detector" value="$(arg detector)"/>
      <arg name="model" value="$(arg model)"/>
      <arg name="class_map" value="$(arg class_map)"/>
      <arg name="semantic" value="$(arg semantic)"/>
      <arg name="params" value="$(arg params)"/>
      <arg name="rviz" value="$(arg rviz)"/>
    </include>
  </group>
</launch>
