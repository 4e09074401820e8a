# Rectangular four-cup gripper (the paper's Fig. 5 right): all cups, or one long side pair.
name: quad-4cup
units: mm
description: Four 20 mm flat cups on a 70 x 40 mm rectangle.
symmetry_deg: 180
body: {length: 110, width: 70, height: 50}
cups:
  - {id: a, x: -35, y: -20, radius: 10}
  - {id: b, x: 35, y: -20, radius: 10}
  - {id: c, x: -35, y: 20, radius: 10}
  - {id: d, x: 35, y: 20, radius: 10}
activation_groups:
  all: [a, b, c, d]
  top-pair: [a, b]
  bottom-pair: [c, d]
