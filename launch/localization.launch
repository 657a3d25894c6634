<?xml version="1.0"?>
<!-- Only localization_node, for users with their own detector: publish
     semloc/DetectionArray on /$(arg robot)/detections (and optionally
     semloc/SceneEstimate on scene, nav_msgs/Odometry on odom).
       roslaunch semloc localization.launch map:=my_map.yaml
       roslaunch semloc localization.launch map:=my_map.yaml detections:=/my_detector/detections -->
<launch>
  <arg name="robot" default="mobe" doc="namespace of the node and its topics"/>
  <arg name="map" default="$(find semloc)/worlds/uc3m.yaml" doc="map file (YAML)"/>
  <arg name="semantic" default="true" doc="fuse scene estimates in when they are published"/>
  <arg name="params" default="" doc="YAML file of model parameters (docs/model.md names)"/>
  <arg name="detections" default="detections" doc="topic of your detector's semloc/DetectionArray"/>
  <arg name="scene" default="scene" doc="topic of semloc/SceneEstimate (optional)"/>
  <arg name="odom" default="odom" doc="topic of nav_msgs/Odometry (optional)"/>
  <arg name="unknown_class" default="drop" doc="drop: a class not in the map makes the message bad; ignore: skip it"/>
  <arg name="initial_node" default="" doc="start at this node (empty: global localization)"/>
  <arg name="rviz" default="false" doc="start RViz on the map, the posterior and the pose (rviz/semloc.rviz)"/>

  <group ns="$(arg robot)">
    <node pkg="semloc" type="localization_node" name="localization_node" output="screen" required="true">
      <param name="map" type="str" value="$(arg map)"/>
      <param name="semantic" value="$(arg semantic)"/>
      <param name="unknown_class" type="str" value="$(arg unknown_class)"/>
      <param name="initial_node" type="str" value="$(arg initial_node)"/>
      <rosparam if="$(eval arg('params') != '')" command="load" file="$(arg params)"/>
      <remap from="detections" to="$(arg detections)"/>
      <remap from="scene" to="$(arg scene)"/>
      <remap from="odom" to="$(arg odom)"/>
    </node>
    <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find semloc)/rviz/semloc.rviz"/>
  </group>
</launch>
