image: m.pgm
resolution: 0.1
origin:
  - 1
  - 2
  - 0.5
negate: true
occupied_thresh: 0.9
free_thresh: 0.1
