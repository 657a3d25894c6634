<?xml version="1.0"?>
<!-- The graph on a ROS 1 bag: rosbag play (with its clock) plays the camera topics (raw or
     compressed), camera_info, odometry and ground truth; recognition_node and
     localization_node run on them with use_sim_time (no camera_node).
       roslaunch semloc bag.launch bag:=run.bag                        # rosbag record of the robot (/mobe/camera/...)
       roslaunch semloc bag.launch bag:=rec.bag camera:=/camera odom:=/odom ground_truth:=/semloc/ground_truth
                                                                       # semloc convert rec.mcap rec.bag
     Only the input topics are played (the bag may also hold the graph's own outputs). -->
<launch>
  <arg name="bag" doc="the ROS 1 bag to play (required; a relative path is taken from the directory roslaunch runs in)"/>
  <arg name="robot" default="mobe" doc="namespace of the nodes and their topics"/>
  <arg name="camera" default="/$(arg robot)/camera" doc="namespace of the camera topics in the bag (/camera for a converted semloc recording)"/>
  <arg name="odom" default="/$(arg robot)/odom" doc="odometry topic in the bag (nav_msgs/Odometry)"/>
  <arg name="ground_truth" default="/$(arg robot)/ground_truth" doc="ground-truth topic in the bag (std_msgs/String JSON), played for monitors and tests"/>
  <arg name="rate" default="1.0" doc="playback speed (rosbag play -r)"/>
  <arg name="loop" default="false" doc="play the bag again when it ends (rosbag play -l)"/>
  <arg name="start" default="0" doc="seconds into the bag to start at (rosbag play -s)"/>
  <arg name="delay" default="3" doc="seconds rosbag play waits after advertising, for the nodes to subscribe (rosbag play -d)"/>
  <arg name="wait_for_subscribers" default="false" doc="rosbag play waits until every played topic has a subscriber"/>
  <arg name="exit_at_end" default="false" doc="end the launch when the bag has been played"/>
  <arg name="image_transport" default="auto" doc="raw, compressed or auto (the variant the bag has)"/>
  <arg name="map" default="$(find semloc)/worlds/uc3m.yaml" doc="map file (YAML)"/>
  <arg name="models" default="" doc="trained recognizers' directory (empty: the models shipped with semloc)"/>
  <arg name="semantic" default="true" doc="fuse scene recognition in (false: plain HMM)"/>
  <arg name="params" default="" doc="YAML file of model parameters (docs/model.md names) for localization_node"/>

  <param name="use_sim_time" value="true"/>
  <arg name="_bag" value="$(eval arg('bag') if arg('bag').startswith('/') else env('PWD') + '/' + arg('bag'))"/>
  <arg name="_flags" value="$(eval ('-l ' if arg('loop') else '') + ('--wait-for-subscribers ' if arg('wait_for_subscribers') else ''))"/>
  <arg name="_rgb" value="$(arg camera)/rgb/image_raw"/>
  <arg name="_depth" value="$(arg camera)/depth/image_raw"/>

  <node pkg="rosbag" type="play" name="rosbag_play" output="screen" required="$(arg exit_at_end)"
        args="--clock -q -r $(arg rate) -s $(arg start) -d $(arg delay) $(arg _flags) $(arg _bag)
              --topics $(arg _rgb) $(arg _rgb)/compressed $(arg _depth) $(arg _depth)/compressedDepth
              $(arg _depth)/compressed $(arg camera)/rgb/camera_info $(arg odom) $(arg ground_truth)"/>

  <group ns="$(arg robot)">
    <node pkg="semloc" type="recognition_node" name="recognition_node" output="screen">
      <param name="map" type="str" value="$(arg map)"/>
      <param name="models" type="str" value="$(arg models)"/>
      <param name="image_transport" type="str" value="$(arg image_transport)"/>
      <remap from="camera/rgb/image_raw" to="$(arg _rgb)"/>
      <remap from="camera/depth/image_raw" to="$(arg _depth)"/>
      <remap from="camera/rgb/camera_info" to="$(arg camera)/rgb/camera_info"/>
    </node>

    <node pkg="semloc" type="localization_node" name="localization_node" output="screen">
      <param name="map" type="str" value="$(arg map)"/>
      <param name="models" type="str" value="$(arg models)"/>
      <param name="semantic" value="$(arg semantic)"/>
      <rosparam if="$(eval arg('params') != '')" command="load" file="$(arg params)"/>
      <remap from="odom" to="$(arg odom)"/>
    </node>
  </group>
</launch>
