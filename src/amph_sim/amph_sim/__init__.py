"""
amph_sim.

PyBullet simulation of the tendon-driven hand with a palm camera and YCB objects: simulator
node, grasp trials and dataset rendering.
"""
