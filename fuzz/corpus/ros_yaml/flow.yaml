{image: m.png, resolution: 1, origin: [0, 0, 0], negate: false, occupied_thresh: 1, free_thresh: 0}
