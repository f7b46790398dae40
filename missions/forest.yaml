# Table 3's formation through a forest of 100 cylinders and cones standing on the ground.
# Its six drones, their slots turned to their heading, cross ~100 m of it; surfaces are 1.5 m
# or more apart. It is layout 3 of `apf-mav evaluate`'s forest row at seed 0, rounded to the
# millimetre (apf_mav/sim/forest.py documents the generator; tests/sim/test_scenarios.py
# checks that this file is that layout). Traditional APF and robust both reach the goal.
version: 1
name: forest
ground: 0.0
goal: [78.503, 64.838, 10.388]
vehicles:
  - {id: leader, role: leader, start: [0, 0, 10.255], system_id: 1}
  - {id: f1, role: follower, start: [-2.313, -1.91, 11.755], slot: {offset: [-2.313, -1.91, 1.5]}, system_id: 2}
  - {id: f2, role: follower, start: [-2.313, -1.91, 8.755], slot: {offset: [-2.313, -1.91, -1.5]}, system_id: 3}
  - {id: f3, role: follower, start: [-4.626, -3.821, 13.255], slot: {offset: [-4.626, -3.821, 3]}, system_id: 4}
  - {id: f4, role: follower, start: [-4.626, -3.821, 10.255], slot: {offset: [-4.626, -3.821, 0]}, system_id: 5}
  - {id: f5, role: follower, start: [-4.626, -3.821, 7.255], slot: {offset: [-4.626, -3.821, -3]}, system_id: 6}
obstacles:
  - {type: cylinder, center: [26.925, 43.843], radius: 1.336, height: 17.242}
  - {type: cylinder, center: [-0.266, 9.494], radius: 0.694, height: 38.485}
  - {type: cone, center: [36.104, 6.966], radius: 2.545, height: 30.83}
  - {type: cylinder, center: [63.166, 57.841], radius: 0.817, height: 16.44}
  - {type: cylinder, center: [63.937, 72.557], radius: 0.642, height: 15.576}
  - {type: cone, center: [21.065, 11.635], radius: 1.507, height: 38.592}
  - {type: cone, center: [27.221, 32.611], radius: 2.81, height: 24.139}
  - {type: cone, center: [67.674, 48.167], radius: 1.785, height: 23.175}
  - {type: cone, center: [52.359, 57.425], radius: 2.83, height: 38.553}
  - {type: cylinder, center: [60.373, 25.57], radius: 1.636, height: 32.198}
  - {type: cylinder, center: [22.047, 37.831], radius: 1.752, height: 17.905}
  - {type: cylinder, center: [64.84, 77.288], radius: 1.489, height: 18.643}
  - {type: cylinder, center: [56.313, 43.686], radius: 0.662, height: 37.226}
  - {type: cylinder, center: [32.112, 16.313], radius: 1.766, height: 39.662}
  - {type: cone, center: [15.053, 28.644], radius: 2.697, height: 39.647}
  - {type: cylinder, center: [60.13, 45.902], radius: 1.353, height: 35.983}
  - {type: cylinder, center: [22.809, 6.234], radius: 1.148, height: 36.074}
  - {type: cylinder, center: [0.754, 23.814], radius: 1.102, height: 27.362}
  - {type: cylinder, center: [82.249, 46.835], radius: 0.539, height: 20.631}
  - {type: cone, center: [4.12, -0.924], radius: 1.009, height: 21.777}
  - {type: cylinder, center: [77.429, 44.302], radius: 1.9, height: 17.19}
  - {type: cone, center: [-8.019, 17.405], radius: 2.121, height: 36.013}
  - {type: cylinder, center: [31.214, 43.871], radius: 1.081, height: 18.665}
  - {type: cylinder, center: [53.559, 32.986], radius: 1.172, height: 32.052}
  - {type: cylinder, center: [52.727, 18.106], radius: 1.293, height: 26.232}
  - {type: cylinder, center: [7.793, 7.017], radius: 1.786, height: 26.771}
  - {type: cylinder, center: [16.737, 39.54], radius: 0.896, height: 31.424}
  - {type: cylinder, center: [50.007, 43.766], radius: 1.356, height: 26.048}
  - {type: cylinder, center: [62.217, 33.143], radius: 1.305, height: 28.534}
  - {type: cylinder, center: [15.792, -1.003], radius: 0.597, height: 25.629}
  - {type: cylinder, center: [41.726, 45.928], radius: 0.982, height: 20.41}
  - {type: cylinder, center: [50.269, 39.693], radius: 0.742, height: 17.409}
  - {type: cylinder, center: [2.731, 14.21], radius: 1.034, height: 37.52}
  - {type: cylinder, center: [40.912, 30.748], radius: 1.61, height: 20.409}
  - {type: cylinder, center: [14.975, 13.303], radius: 1.439, height: 25.378}
  - {type: cone, center: [37.674, 25.04], radius: 2.612, height: 29.425}
  - {type: cone, center: [86.992, 53.311], radius: 2.682, height: 20.547}
  - {type: cone, center: [66.438, 34.065], radius: 1.345, height: 24.708}
  - {type: cone, center: [68.936, 61.185], radius: 1.481, height: 24.018}
  - {type: cylinder, center: [61.706, 63.565], radius: 0.694, height: 17.703}
  - {type: cylinder, center: [58.824, 52.517], radius: 1.915, height: 31.844}
  - {type: cone, center: [44.86, 36.09], radius: 2.743, height: 38.285}
  - {type: cylinder, center: [33.934, 47.725], radius: 1.503, height: 36.762}
  - {type: cylinder, center: [65.857, 29.891], radius: 0.751, height: 15.36}
  - {type: cylinder, center: [56.44, 48.14], radius: 0.961, height: 15.58}
  - {type: cylinder, center: [5.772, 22.982], radius: 1.831, height: 20.765}
  - {type: cylinder, center: [8.799, 17.316], radius: 1.263, height: 32.831}
  - {type: cylinder, center: [24.008, -3.189], radius: 1.47, height: 15.047}
  - {type: cylinder, center: [41.504, 42.893], radius: 0.538, height: 21.312}
  - {type: cylinder, center: [29.874, 10.738], radius: 1.482, height: 16.49}
  - {type: cylinder, center: [40.365, 58.551], radius: 0.578, height: 17.938}
  - {type: cylinder, center: [23.184, 27.557], radius: 1.679, height: 28.097}
  - {type: cylinder, center: [9.451, -1.245], radius: 1.4, height: 18.202}
  - {type: cylinder, center: [81.235, 41.725], radius: 0.714, height: 38.803}
  - {type: cone, center: [16.457, -11.844], radius: 2.124, height: 44.349}
  - {type: cone, center: [74.284, 49.667], radius: 1.122, height: 38.017}
  - {type: cylinder, center: [74.951, 37.017], radius: 1.227, height: 28.347}
  - {type: cylinder, center: [11.373, 22.361], radius: 1.034, height: 22.522}
  - {type: cylinder, center: [-1.358, 15.366], radius: 1.506, height: 37.398}
  - {type: cylinder, center: [33.328, 33.879], radius: 1.426, height: 22.765}
  - {type: cone, center: [45.118, 56.929], radius: 2.276, height: 40.235}
  - {type: cylinder, center: [63.003, 51.224], radius: 0.724, height: 24.034}
  - {type: cone, center: [58.13, 71.485], radius: 2.037, height: 35.667}
  - {type: cylinder, center: [38.148, 15.181], radius: 0.944, height: 29.929}
  - {type: cylinder, center: [62.111, 38.689], radius: 0.594, height: 37.625}
  - {type: cylinder, center: [44.85, 26.461], radius: 0.654, height: 33.871}
  - {type: cylinder, center: [8.935, -10.527], radius: 1.033, height: 16.515}
  - {type: cylinder, center: [9.393, 32.514], radius: 1.92, height: 39.243}
  - {type: cone, center: [49.037, 64.513], radius: 2.527, height: 33.27}
  - {type: cylinder, center: [37.822, 52.556], radius: 1.11, height: 30.99}
  - {type: cylinder, center: [47.839, 25.105], radius: 0.923, height: 24.953}
  - {type: cylinder, center: [-6.779, 12.46], radius: 1.118, height: 34.787}
  - {type: cylinder, center: [43.88, 48.844], radius: 0.509, height: 38.779}
  - {type: cone, center: [17.86, 19.61], radius: 1.92, height: 30.402}
  - {type: cylinder, center: [80.198, 57.863], radius: 1.385, height: 31.813}
  - {type: cone, center: [73.306, 54.192], radius: 1.277, height: 41.288}
  - {type: cone, center: [52.825, 27.001], radius: 1.174, height: 37.92}
  - {type: cylinder, center: [13.737, 5.654], radius: 1.795, height: 27.517}
  - {type: cylinder, center: [81.113, 51.077], radius: 1.754, height: 31.347}
  - {type: cylinder, center: [18.722, -0.399], radius: 0.803, height: 34.093}
  - {type: cone, center: [9.917, 11.414], radius: 1.01, height: 32.685}
  - {type: cylinder, center: [66.912, 67.292], radius: 1.374, height: 32.37}
  - {type: cylinder, center: [37.285, 36.713], radius: 1.252, height: 18.621}
  - {type: cylinder, center: [47.847, 18.756], radius: 1.779, height: 17.846}
  - {type: cone, center: [42.152, 10.495], radius: 1.304, height: 35.952}
  - {type: cylinder, center: [13.517, -5.121], radius: 1.059, height: 28.691}
  - {type: cylinder, center: [29.454, -1.288], radius: 1.52, height: 27.062}
  - {type: cone, center: [26.609, 19.251], radius: 1.432, height: 25.717}
  - {type: cylinder, center: [30.177, 38.479], radius: 1.209, height: 19.888}
  - {type: cylinder, center: [53.302, 68.819], radius: 1.873, height: 34.268}
  - {type: cylinder, center: [70.746, 43.58], radius: 1.372, height: 37.356}
  - {type: cylinder, center: [56.146, 28.606], radius: 0.742, height: 28.086}
  - {type: cylinder, center: [19.916, -7.408], radius: 1.789, height: 28.305}
  - {type: cylinder, center: [85.612, 45.65], radius: 0.554, height: 33.799}
  - {type: cylinder, center: [56.695, 38.524], radius: 1.148, height: 30.686}
  - {type: cylinder, center: [38.416, 19.753], radius: 1.138, height: 17.881}
  - {type: cone, center: [26.925, 7.619], radius: 1.075, height: 39.678}
  - {type: cylinder, center: [44.915, 44.25], radius: 0.627, height: 36.041}
  - {type: cylinder, center: [34.123, 29.17], radius: 1.155, height: 22.985}
  - {type: cylinder, center: [-0.57, 19.796], radius: 0.88, height: 26.443}
planner:
  method: robust
