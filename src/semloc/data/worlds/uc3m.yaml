semloc_map: 2
name: uc3m
frame: map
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
- {id: laboratory, extent: [0.0, 0.0, 13.0, 13.0]}
- {id: garage, extent: [0.0, -13.5, 13.0, -0.5]}
- {id: classroom, extent: [13.5, -4.5, 26.5, 8.5]}
nodes:
- {id: 0, supernode: laboratory, object: chair, kind: object, heading: 0.0, position: [9.4, 6.5]}
- {id: 1, supernode: laboratory, object: table, kind: object, heading: 0.6, position: [8.398, 7.799]}
- {id: 2, supernode: laboratory, object: monitor, kind: object, heading: 1.2, position: [7.333, 8.644]}
- {id: 3, supernode: laboratory, object: cabinet, kind: object, heading: 1.9, position: [5.756, 8.676]}
- {id: 4, supernode: laboratory, object: chair, kind: object, heading: 2.6, position: [4.529, 7.686]}
- {id: 5, supernode: laboratory, object: table, kind: object, heading: -2.8, position: [4.333, 5.73]}
- {id: 6, supernode: laboratory, object: monitor, kind: object, heading: -2.1, position: [5.339, 4.515]}
- {id: 7, supernode: laboratory, object: door, kind: door, heading: -1.5, position: [10.0, -0.5]}
- {id: 8, supernode: garage, object: shelf, kind: object, heading: -1.0, position: [7.743, -8.935]}
- {id: 9, supernode: garage, object: bicycle, kind: object, heading: -0.3, position: [8.697, -7.68]}
- {id: 10, supernode: garage, object: cabinet, kind: object, heading: 0.5, position: [8.518, -5.897]}
- {id: 11, supernode: garage, object: shelf, kind: object, heading: 1.3, position: [7.129, -4.736]}
- {id: 12, supernode: garage, object: bicycle, kind: object, heading: 2.2, position: [5.117, -5.1]}
- {id: 13, supernode: classroom, object: door, kind: door, heading: 3.0, position: [13.0, 3.5]}
- {id: 14, supernode: classroom, object: chair, kind: object, heading: -2.6, position: [18.029, 0.814]}
- {id: 15, supernode: classroom, object: table, kind: object, heading: -1.9, position: [19.256, -0.176]}
- {id: 16, supernode: classroom, object: whiteboard, kind: object, heading: -1.2, position: [20.833, -0.144]}
- {id: 17, supernode: classroom, object: chair, kind: object, heading: -0.5, position: [22.018, 0.897]}
- {id: 18, supernode: classroom, object: table, kind: object, heading: 0.3, position: [22.197, 2.68]}
- {id: 19, supernode: classroom, object: monitor, kind: object, heading: 1.0, position: [21.243, 3.935]}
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
