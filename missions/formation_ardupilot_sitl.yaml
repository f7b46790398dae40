# Three ArduCopter 4.6 SITL instances, as the ardupilot-sitl launcher starts them:
# instance i has SYSID_THISMAV i+1, sends MAVLink 2 to udpin://127.0.0.1:14540+i, and stands
# i × 5 m east of 47.397742, 8.545594 at 489.4 m AMSL — the homes below, the origin here.
# A leader and two followers in a V climb to their starts, fly 40 m north past a cylinder
# and a cone, return to above their homes on their own altitude layers and land.
version: 1
name: formation_ardupilot_sitl
origin: {lat: 47.397742, lon: 8.545594, alt: 489.4}
ground: 0.0
goal: [5, 44, 10]
vehicles:
  # The leader is the middle instance, so that no two climb-outs cross on the way to the
  # starts.
  - {id: leader, role: leader, start: [5, 6, 8], home: [5, 0], system_id: 2,
     connection: "udpin://127.0.0.1:14541"}
  - id: f1
    role: follower
    start: [1, 2, 8]
    home: [0, 0]
    slot: {offset: [-4, -4, 0]}
    system_id: 1
    connection: "udpin://127.0.0.1:14540"
  - id: f2
    role: follower
    start: [9, 2, 8]
    home: [10, 0]
    slot: {offset: [4, -4, 0]}
    system_id: 3
    connection: "udpin://127.0.0.1:14542"
obstacles:
  - {type: cylinder, center: [5, 20], radius: 2.0, height: 25.0}
  - {type: cone, center: [13, 31], radius: 3.0, height: 20.0}
planner:
  method: robust
flight:
  rate_hz: 20
  cruise_speed: 2.5
  max_speed: 5.0
  min_altitude: 2.0
  goal_tolerance: 0.7      # SITL's GPS altitudes disagree by decimetres
  slot_tolerance: 1.2
  min_separation: 2.0
  arrival_hold_s: 2.0
  link_timeout_s: 1.5
  ready_timeout_s: 120     # ArduCopter uses GPS ~42 s after boot
  yaw: fixed
  on_arrival: return
  on_abort: land
  geofence: {min: [-30, -30, 0], max: [40, 70, 30]}
  controller_system_id: 245
