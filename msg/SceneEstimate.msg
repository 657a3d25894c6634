# Scene recognition of one image (docs/model.md section 7).
# p0: the classifier's initial prediction P0(xi_k), aligned with scene_names.
# posterior: P(xi_k | O), reclassified with the image's detections.
Header header
string[] scene_names
float32[] p0
float32[] posterior
