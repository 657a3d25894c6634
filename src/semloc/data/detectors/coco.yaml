# semloc class map: the 80 COCO labels of a YOLO model (YOLOv5/v8/11 exported by Ultralytics)
# -> the map's object classes. Format: docs/perception.md, "Bring your own detector".
#
# Copy this file to edit it for your building. The copy should drop the
# `unknown_classes: ignore` line, so that an entry naming a class your map does
# not have (a typo, say) stops semloc at start instead of being skipped. This
# shipped file covers every indoor class semloc's simulator draws, more than any
# one map has, so it ignores entries whose class the map lacks (the start-up log
# lists them). Labels not under `map:` are ignored (person, cup, ...). Several
# labels may map to one class: their scores are added.
semloc_class_map: 1
unknown_classes: ignore
map:
  chair: chair
  dining table: table
  tv: monitor
  laptop: laptop
  bicycle: bicycle
  couch: sofa
  bed: bed
  sink: sink
  refrigerator: refrigerator
  toilet: toilet
  potted plant: potted_plant
  oven: oven
# The model's labels in output order (COCO's 80). An ONNX file exported by
# Ultralytics also carries them as metadata; both must then agree.
names: [person, bicycle, car, motorcycle, airplane, bus, train, truck, boat, traffic light,
  fire hydrant, stop sign, parking meter, bench, bird, cat, dog, horse, sheep, cow,
  elephant, bear, zebra, giraffe, backpack, umbrella, handbag, tie, suitcase, frisbee,
  skis, snowboard, sports ball, kite, baseball bat, baseball glove, skateboard, surfboard, tennis racket, bottle,
  wine glass, cup, fork, knife, spoon, bowl, banana, apple, sandwich, orange,
  broccoli, carrot, hot dog, pizza, donut, cake, chair, couch, potted plant, bed,
  dining table, toilet, tv, laptop, mouse, remote, keyboard, cell phone, microwave, oven,
  toaster, sink, refrigerator, book, clock, vase, scissors, teddy bear, hair drier, toothbrush]
