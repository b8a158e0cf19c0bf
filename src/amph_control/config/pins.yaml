# Pin map of the real hand's motor driver: BCM GPIO numbers (or gpiozero pin names).
#
# Per motor one L293D channel and one quadrature encoder:
#   forward, backward: the L293D inputs (1A/2A, 3A/4A) of the channel
#   enable:            the L293D enable pin (EN1,2 / EN3,4), or null when EN is tied to 5 V.
#                      gpiozero's Motor PWMs forward/backward and holds enable high; the
#                      driver pulls it low while the motors are disabled (POWER_DOWN: coast)
#   encoder_a/_b:      the encoder's A and B outputs
#   invert_encoder:    true if the count falls while the motor winds the tendon in
#   invert_motor:      true if "forward" unwinds the tendon (swap in software, not with a soldering iron)
#
# Six motors with an enable pin each need 30 GPIOs; a Raspberry Pi has 28 (BCM 0-27), so this
# default map ties every EN to 5 V: 24 pins, leaving BCM 2/3 (I2C) free, e.g. for enable pins
# of two motors. The UART pins 14/15 are used: disable the serial console (raspi-config).
motors:
  thumb_flex:     {forward: 4,  backward: 17, enable: null, encoder_a: 27, encoder_b: 22}
  index_flex:     {forward: 5,  backward: 6,  enable: null, encoder_a: 13, encoder_b: 19}
  middle_flex:    {forward: 12, backward: 16, enable: null, encoder_a: 20, encoder_b: 21}
  ring_flex:      {forward: 23, backward: 24, enable: null, encoder_a: 25, encoder_b: 8}
  little_flex:    {forward: 7,  backward: 9,  enable: null, encoder_a: 10, encoder_b: 11}
  thumb_rotation: {forward: 14, backward: 15, enable: null, encoder_a: 18, encoder_b: 26}
