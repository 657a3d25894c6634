semloc_map: 1
name: uc3m
objects:
- door
- chair
- table
- monitor
- cabinet
- shelf
- bicycle
- whiteboard
scenes:
- laboratory
- garage
- classroom
supernodes:
- {id: laboratory}
- {id: garage}
- {id: classroom}
nodes:
- {id: 0, supernode: laboratory, object: chair, kind: object, heading: 0.0}
- {id: 1, supernode: laboratory, object: table, kind: object, heading: 0.6}
- {id: 2, supernode: laboratory, object: monitor, kind: object, heading: 1.2}
- {id: 3, supernode: laboratory, object: cabinet, kind: object, heading: 1.9}
- {id: 4, supernode: laboratory, object: chair, kind: object, heading: 2.6}
- {id: 5, supernode: laboratory, object: table, kind: object, heading: -2.8}
- {id: 6, supernode: laboratory, object: monitor, kind: object, heading: -2.1}
- {id: 7, supernode: laboratory, object: door, kind: door, heading: -1.5}
- {id: 8, supernode: garage, object: shelf, kind: object, heading: -1.0}
- {id: 9, supernode: garage, object: bicycle, kind: object, heading: -0.3}
- {id: 10, supernode: garage, object: cabinet, kind: object, heading: 0.5}
- {id: 11, supernode: garage, object: shelf, kind: object, heading: 1.3}
- {id: 12, supernode: garage, object: bicycle, kind: object, heading: 2.2}
- {id: 13, supernode: classroom, object: door, kind: door, heading: 3.0}
- {id: 14, supernode: classroom, object: chair, kind: object, heading: -2.6}
- {id: 15, supernode: classroom, object: table, kind: object, heading: -1.9}
- {id: 16, supernode: classroom, object: whiteboard, kind: object, heading: -1.2}
- {id: 17, supernode: classroom, object: chair, kind: object, heading: -0.5}
- {id: 18, supernode: classroom, object: table, kind: object, heading: 0.3}
- {id: 19, supernode: classroom, object: monitor, kind: object, heading: 1.0}
edges:
- {from: 0, to: 1, bearing: 0.6, bearing_back: -0.6}
- {from: 1, to: 2, bearing: 0.6, bearing_back: -0.6}
- {from: 2, to: 3, bearing: 0.7, bearing_back: -0.7}
- {from: 3, to: 4, bearing: 0.7, bearing_back: -0.7}
- {from: 4, to: 5, bearing: 0.883, bearing_back: -0.883}
- {from: 5, to: 6, bearing: 0.7, bearing_back: -0.7}
- {from: 6, to: 7, bearing: 0.6, bearing_back: -0.6}
- {from: 0, to: 6, bearing: -2.1, bearing_back: 2.1}
- {from: 1, to: 5, bearing: 2.883, bearing_back: -2.883}
- {from: 7, to: 8, bearing: 0.5, bearing_back: -0.5}
- {from: 8, to: 9, bearing: 0.7, bearing_back: -0.7}
- {from: 9, to: 10, bearing: 0.8, bearing_back: -0.8}
- {from: 10, to: 11, bearing: 0.8, bearing_back: -0.8}
- {from: 11, to: 12, bearing: 0.9, bearing_back: -0.9}
- {from: 8, to: 12, bearing: -3.083, bearing_back: 3.083}
- {from: 0, to: 13, bearing: 3.0, bearing_back: -3.0}
- {from: 4, to: 13, bearing: 0.4, bearing_back: -0.4}
- {from: 13, to: 14, bearing: 0.683, bearing_back: -0.683}
- {from: 14, to: 15, bearing: 0.7, bearing_back: -0.7}
- {from: 15, to: 16, bearing: 0.7, bearing_back: -0.7}
- {from: 16, to: 17, bearing: 0.7, bearing_back: -0.7}
- {from: 17, to: 18, bearing: 0.8, bearing_back: -0.8}
- {from: 18, to: 19, bearing: 0.7, bearing_back: -0.7}
- {from: 14, to: 18, bearing: 2.9, bearing_back: -2.9}
- {from: 13, to: 19, bearing: -2.0, bearing_back: 2.0}
