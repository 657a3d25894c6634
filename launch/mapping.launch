<?xml version="1.0"?>
<!-- Build a map while the robot is driven (docs/mapping.md "Mapping live"): the camera (the Xtion, or a
     recording), recognition_node (detections with 3-D positions from depth) and mapping_node (the map so far
     on mapping_node/map and /markers, save_map writes it; room marks on /semloc/room_mark). No localization.
       roslaunch semloc mapping.launch template:=worlds/uc3m.yaml bridge:=true     # drive with semloc teleop
       roslaunch semloc mapping.launch recording:=tour.mcap rate:=2                  # the same on a recording
       rosservice call /mobe/save_map "{path: built.yaml}"                           # write the map so far
       rosservice call /mobe/mapping_node/mark_room "{room: lab, scene: laboratory}" -->
<launch>
  <arg name="robot" default="mobe" doc="the robot's name, the namespace of every node and topic"/>
  <arg name="template" default="$(find semloc)/worlds/uc3m.yaml" doc="a map file whose object classes and scene names the built map uses (nothing else of it)"/>
  <arg name="out" default="built_map.yaml" doc="where save_map writes when its request has no path (relative: the directory roslaunch runs in)"/>
  <arg name="recording" default="" doc="an MCAP or ROS 1 bag to replay instead of the live camera (empty: the Xtion)"/>
  <arg name="rate" default="1.0" doc="replay speed (recording)"/>
  <arg name="device_id" default="#1" doc="OpenNI2 device (live camera)"/>
  <arg name="models" default="" doc="trained recognizers' directory (empty: the models shipped with semloc)"/>
  <arg name="detector" default="svm" doc="detector backend: svm, onnx (with model, class_map) or topic (docs/perception.md)"/>
  <arg name="model" default="" doc="the ONNX model file (detector onnx)"/>
  <arg name="class_map" default="" doc="class map YAML or a shipped one by name (detector onnx; default coco)"/>
  <arg name="publish_period" default="1.0" doc="seconds between two publications of the map so far"/>
  <arg name="settings" default="" doc="YAML file of mapping settings (mapping/NAME, pipeline/NAME) for mapping_node"/>
  <arg name="bridge" default="false" doc="start the Zenoh bridge: semloc teleop drives and marks rooms, semloc monitor shows the map so far"/>
  <arg name="bridge_config" default="$(find semloc)/firmware_config/zenoh/robot.json5" doc="Zenoh configuration of the bridge"/>
  <arg name="bridge_listen" default="" doc="Zenoh endpoints the bridge listens on instead of the configuration's (e.g. tcp/127.0.0.1:7447)"/>
  <arg name="_driver" value="$(eval 'openni2' if arg('recording') == '' else 'mcap')"/>

  <group ns="$(arg robot)">
    <group ns="camera">
      <node pkg="semloc" type="camera_node" name="camera_node" output="screen" required="true">
        <param name="stats/start_attempts" value="0"/>
        <param name="driver" value="$(arg _driver)"/>
        <param name="device_id" type="str" value="$(arg device_id)"/>
        <param name="recording" type="str" value="$(arg recording)"/>
        <param name="rate" value="$(arg rate)"/>
        <remap from="odom" to="/$(arg robot)/odom"/>
        <remap from="ground_truth" to="/$(arg robot)/ground_truth"/>
      </node>
    </group>

    <node pkg="semloc" type="recognition_node" name="recognition_node" output="screen" required="true">
      <param name="map" type="str" value="$(arg template)"/>
      <param name="models" type="str" value="$(arg models)"/>
      <param name="detector" type="str" value="$(arg detector)"/>
      <param name="model" type="str" value="$(arg model)"/>
      <param name="class_map" type="str" value="$(arg class_map)"/>
    </node>

    <node pkg="semloc" type="mapping_node" name="mapping_node" output="screen" required="true">
      <param name="template" type="str" value="$(arg template)"/>
      <param name="map_out" type="str" value="$(arg out)"/>
      <param name="publish_period" value="$(arg publish_period)"/>
      <rosparam if="$(eval arg('settings') != '')" command="load" file="$(arg settings)"/>
    </node>

    <node if="$(arg bridge)" pkg="semloc" type="zenoh_bridge" name="zenoh_bridge" output="screen" respawn="true">
      <param name="robot" type="str" value="$(arg robot)"/>
      <param name="config" type="str" value="$(arg bridge_config)"/>
      <param name="listen" type="str" value="$(arg bridge_listen)"/>
      <param name="base_profile" type="str" value="$(find semloc)/firmware_config/robot/mobe.yaml"/>
      <!-- the map so far, served on semloc/<robot>/map (the monitor redraws it when it changes) -->
      <remap from="built_map" to="mapping_node/map"/>
    </node>
  </group>
</launch>
