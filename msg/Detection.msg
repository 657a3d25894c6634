# One object (or door) detection, in the camera frame.
# class_name/probability: the detector's top class and its confidence.
# class_probs: the full class-probability vector q over class_names of the
#   enclosing DetectionArray (docs/model.md section 4); leave it empty if the
#   detector gives only its top class (q is then completed uniformly).
# bbox: image bounding box (x_offset, y_offset, width, height), pixels;
#   width = height = 0 when unknown.
# position: 3-D centre in the camera optical frame (metres), valid only
#   when has_position is true.
string class_name
float32 probability
float32[] class_probs
sensor_msgs/RegionOfInterest bbox
geometry_msgs/Point position
bool has_position
