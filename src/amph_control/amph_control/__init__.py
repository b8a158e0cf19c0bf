"""
amph_control.

Hand controller (state machine, grasp postures), motor driver for the real tendon-driven hand
(gpiozero, PID), operator touchscreen GUI and bring-up.
"""
