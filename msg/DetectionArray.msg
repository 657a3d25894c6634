# The detections of one image. header.stamp is the image's stamp and
# header.frame_id its optical frame.
# class_names: the vocabulary that Detection.class_probs is aligned with
#   (may be empty when no detection carries a vector).
Header header
string[] class_names
Detection[] detections
