# A rectangular foam pad beside a cup: shows rectangular contact pads. Not in the default
# library because every yaw of a rectangle needs its own convolution (slower matching).
name: foam-pad
units: mm
description: 60 x 30 mm foam pad plus a 20 mm cup.
symmetry_deg: 180
body: {length: 110, width: 40, height: 50}
cups:
  - {id: pad, x: -15, y: 0, shape: rect, width: 60, height: 30}
  - {id: cup, x: 35, y: 0, radius: 10}
activation_groups:
  all: [pad, cup]
  pad: [pad]
