# Grasp postures of the tendon-driven hand: six motor targets per posture and a speed.
#
# Motors, in order: the five flexor tendon motors (thumb, index, middle, ring, little)
# and the thumb rotation (opposition) motor. Targets are motor output-shaft angles in
# radians: 0 = tendon slack / fingers extended by their springs; larger = more tendon
# wound on the spool = more flexion. Thumb rotation: 0 = thumb beside the index, larger =
# rotated into opposition. The lateral grasp's 0.35 (a little rotated, the thumb's pad on the
# index's side): in simulation with the hinge-limit fix (issue #3) the gelatin box held
# 54 of 60 trials at 0.35, 52 at 0.25, 51 at 0.3, 43 at 0.
# speed: how fast setpoints ramp towards the targets, in rad/s of motor angle.
#
# sequence: how a grasp executes. First the `preshape` motors (the thumb rotation) ramp to
# the grasp's values while the others stay where they are, as a wearer pre-shapes the hand
# before reaching; once those are measured within tolerance_rad of their targets (or
# timeout_s after their setpoints got there, so a blocked thumb cannot stall the grasp),
# every motor ramps to the posture. Skipped when the thumb is already there. Open and
# power down move every motor at once.
motors: [thumb_flex, index_flex, middle_flex, ring_flex, little_flex, thumb_rotation]
limits:
  thumb_flex:     [0.0, 7.0]
  index_flex:     [0.0, 7.0]
  middle_flex:    [0.0, 7.0]
  ring_flex:      [0.0, 7.0]
  little_flex:    [0.0, 7.0]
  thumb_rotation: [0.0, 1.6]
sequence:
  preshape: [thumb_rotation]
  tolerance_rad: 0.03
  timeout_s: 1.0
postures:
  open:        {targets: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], speed: 12.0}
  cylindrical: {targets: [3.0, 7.0, 7.0, 7.0, 7.0, 0.8], speed: 8.0}
  spherical:   {targets: [3.0, 5.5, 5.5, 5.5, 5.5, 0.8], speed: 8.0}
  hook:        {targets: [0.0, 7.0, 7.0, 7.0, 7.0, 0.0], speed: 8.0}   # thumb out, fingers fully curled round a bar
  lateral:     {targets: [6.0, 7.0, 7.0, 7.0, 7.0, 0.35], speed: 8.0}
  pinch:       {targets: [1.0, 5.0, 0.0, 0.0, 0.0, 1.5], speed: 6.0}
  tripod:      {targets: [2.0, 5.5, 5.5, 0.0, 0.0, 1.5], speed: 6.0}
