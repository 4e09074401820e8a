# One 20 mm bellows cup: rotation invariant, the fallback for small items.
name: single-cup
units: mm
description: One 20 mm bellows cup.
symmetry_deg: 360
body: {length: 30, width: 30, height: 80}
cups:
  - {id: a, x: 0, y: 0, radius: 10}
activation_groups:
  all: [a]
