# The shipped formation, ready to fly on mock vehicles: Table 3's leader and five followers
# (the same slots) lifted 8 m above the ground, through the obstacles of
# paper_formation.yaml (tops lifted by 8 m too). Each vehicle stands on its own home point
# and takes off from there; the flight forms up on the starts before the mission.
# Table 3 stacks followers in columns (f1 above f2; f3, f4, f5), so landing in place at the
# goal is refused: on arrival the formation returns, each vehicle on its own altitude
# layer, to above its home and lands there.
version: 1
name: formation
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
ground: 0.0
goal: [72, 73, 48]
vehicles:
  - {id: leader, role: leader, start: [0, 0, 8], home: [0, 0], system_id: 1, connection: mock}
  - id: f1
    role: follower
    start: [-3, 0, 9.5]
    home: [-3, 2.5]
    slot: {offset: [-3, 0, 1.5]}
    system_id: 2
    connection: mock
  - id: f2
    role: follower
    start: [-3, 0, 6.5]
    home: [-3, -2.5]
    slot: {offset: [-3, 0, -1.5]}
    system_id: 3
    connection: mock
  - id: f3
    role: follower
    start: [-6, 0, 11]
    home: [-6, 4]
    slot: {distance: 6.708204, azimuth_deg: 0, elevation_deg: -26.565051}  # = offset [-6, 0, 3]
    system_id: 4
    connection: mock
  - id: f4
    role: follower
    start: [-6, 0, 8]
    home: [-6, 0]
    slot: {offset: [-6, 0, 0]}
    system_id: 5
    connection: mock
  - id: f5
    role: follower
    start: [-6, 0, 5]
    home: [-6, -4]
    slot: {offset: [-6, 0, -3]}
    system_id: 6
    connection: mock
obstacles:
  - {type: cylinder, center: [13.69, 15.30], radius: 3.0, height: 58.0}
  - {type: cylinder, center: [27.0, 21.0], radius: 2.5, height: 53.0}
  - {type: cylinder, center: [36.0, 40.5], radius: 3.0, height: 63.0}
  - {type: cylinder, center: [50.0, 47.0], radius: 2.0, height: 58.0}
  - {type: cylinder, center: [58.0, 63.0], radius: 3.5, height: 68.0}
  - {type: cone, center: [75.16, 76.20], radius: 9.0, height: 68.0}
planner:
  method: robust
flight:
  rate_hz: 20
  cruise_speed: 3.0
  max_speed: 6.0
  min_altitude: 1.0
  goal_tolerance: 0.5
  slot_tolerance: 1.0
  min_separation: 1.5
  arrival_hold_s: 2.0
  link_timeout_s: 1.0
  yaw: fixed
  on_arrival: return
  on_abort: land
  geofence: {min: [-20, -20, 0], max: [120, 120, 80]}
  controller_system_id: 245
