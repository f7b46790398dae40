# Paper scenario 1 — target unreachability (GNRON): a single drone flies from (0, 0, 0) to
# (37, 36, 40); the target lies 0.8 m from the surface of a cone (axis 2.8 m away, radius
# 2 m at z = 40). Traditional APF cannot settle on the target: the cone's repulsion, which
# does not fade near the target, pushes the drone off it and it hovers in a second minimum
# beside the goal. The improved repulsion (× ρ_g^ℜ) fades as ρ_g → 0.
version: 1
name: paper-target-near-cone
ground: null
goal: [37, 36, 40]
vehicles:
  - {id: uav0, role: leader, start: [0, 0, 0], system_id: 1}
obstacles:
  - {type: cone, center: [39.0, 38.0], radius: 6.0, height: 60.0}
planner:
  method: robust
