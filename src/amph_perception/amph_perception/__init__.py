"""
amph_perception.

Palm camera, neural grasp classifier, labelled examples and dataset, trainer and retraining
service, EMG sources, features and gesture classifier.
"""
