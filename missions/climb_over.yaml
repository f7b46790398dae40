# A formation facing a wall it can fly over: Table 3's six drones, flying east at 8 m,
# meet 21 cylinders 12 m tall standing in a row across their way, 60 m from end to end and
# 0.6 m apart (no drone passes between). Going round is 2 x 31 m; climbing over the tops is
# 2 x 5.5 m and the geofence top is 40 m: robust's climb_over escape lifts each drone over
# the wall and the planner brings it down to its slot beyond. Without climb_over the
# formation goes round the end of the wall.
version: 1
name: climb-over
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
ground: 0.0
goal: [70, 0, 8]
vehicles:
  - {id: leader, role: leader, start: [0, 0, 8], system_id: 1}
  - {id: f1, role: follower, start: [-3, 0, 9.5], slot: {offset: [-3, 0, 1.5]}, system_id: 2}
  - {id: f2, role: follower, start: [-3, 0, 6.5], slot: {offset: [-3, 0, -1.5]}, system_id: 3}
  - {id: f3, role: follower, start: [-6, 0, 11], slot: {offset: [-6, 0, 3]}, system_id: 4}
  - {id: f4, role: follower, start: [-6, 0, 8], slot: {offset: [-6, 0, 0]}, system_id: 5}
  - {id: f5, role: follower, start: [-6, 0, 5], slot: {offset: [-6, 0, -3]}, system_id: 6}
obstacles:
  - {type: cylinder, center: [35, -30], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -27], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -24], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -21], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -18], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -15], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -12], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -9], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -6], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, -3], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 0], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 3], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 6], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 9], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 12], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 15], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 18], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 21], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 24], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 27], radius: 1.2, height: 12}
  - {type: cylinder, center: [35, 30], radius: 1.2, height: 12}
planner:
  method: robust
flight:
  geofence: {min: [-20, -50, 0], max: [100, 50, 40]}
