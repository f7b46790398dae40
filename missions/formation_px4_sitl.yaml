# Three PX4 SITL instances (SIH quadrotors), as the README's SITL recipe starts them:
# instance i listens for MAVSDK on udpin://127.0.0.1:14540+i and has system id i+1.
# Each instance must stand on its own home (PX4_HOME_LAT/LON of the recipe):
#   leader (0, 0)    = 47.3977420, 8.5455940
#   f1     (-4, 4)   = 47.3977780, 8.5455410
#   f2     (-4, -4)  = 47.3977060, 8.5455410
# at the origin's altitude (PX4_HOME_ALT=488). A leader and two followers in a V fly
# 40 m north-east past two cylinders, then return to above their homes and land.
version: 1
name: formation_px4_sitl
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
ground: 0.0
goal: [30, 28, 10]
vehicles:
  - {id: leader, role: leader, start: [0, 0, 8], home: [0, 0], system_id: 1,
     connection: "udpin://127.0.0.1:14540"}
  - id: f1
    role: follower
    start: [-4, 4, 8]
    home: [-4, 4]
    slot: {offset: [-4, 4, 0]}
    system_id: 2
    connection: "udpin://127.0.0.1:14541"
  - id: f2
    role: follower
    start: [-4, -4, 8]
    home: [-4, -4]
    slot: {offset: [-4, -4, 0]}
    system_id: 3
    connection: "udpin://127.0.0.1:14542"
obstacles:
  - {type: cylinder, center: [12, 14], radius: 2.0, height: 25.0}
  - {type: cylinder, center: [22, 16], radius: 1.5, height: 25.0}
planner:
  method: robust
flight:
  rate_hz: 20
  cruise_speed: 2.5
  max_speed: 5.0
  min_altitude: 2.0
  goal_tolerance: 0.7      # PX4 SITL's GPS altitudes disagree by decimetres
  slot_tolerance: 1.2
  min_separation: 2.0
  arrival_hold_s: 2.0
  link_timeout_s: 1.5
  yaw: fixed
  on_arrival: return
  on_abort: land
  geofence: {min: [-30, -30, 0], max: [60, 60, 30]}
  controller_system_id: 245
