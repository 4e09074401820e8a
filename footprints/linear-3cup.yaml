# Linear gripper with three cups on one vacuum rail and four activation patterns
# (the paper's Fig. 5 left; the configuration of its real-world experiment).
name: linear-3cup
units: mm
description: Three 24 mm bellows cups at 50 mm pitch on a linear rail.
symmetry_deg: 180
body: {length: 160, width: 40, height: 60}
cups:
  - {id: a, x: -50, y: 0, radius: 12}
  - {id: b, x: 0, y: 0, radius: 12}
  - {id: c, x: 50, y: 0, radius: 12}
activation_groups:
  all: [a, b, c]
  centre: [b]
  left-pair: [a, b]
  right-pair: [b, c]
